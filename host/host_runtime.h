// Host-side convenience around the runtime: read a model file into aligned memory, size
// and allocate an arena, build a Pipeline (runtime/graph/pipeline.h, the runtime's one
// entry point). The allocation happens here, in the tool, never inside the runtime.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "host/model_writer.h"
#include "runtime/graph/pipeline.h"

namespace dtrt {

struct HostModel {
  AlignedBytes bytes;
  ModelFile file;
};
// Reads, parses and verifies the model: every weight the config names present with the
// config's shape (bind_from_model, and the decoder's when the file has them). So that a
// config is trusted only once the weights in the file agree with it, before anything is
// sized from it: a crafted 8 MB model whose config claims huge sizes used to cost
// gigabytes of arena and seconds of set-up before "shape mismatch".
Status load_model(const std::string& path, HostModel* out);
// The same checks for a parsed model (make_pipeline runs them before it plans).
Status verify_model_weights(const ModelFile& model);

// kBadModelFile "model file WHAT: tensor 'NAME' holds NaN or Inf (element I)" for the first
// non-finite f32 / bf16 / f16 weight or int8 scale (docs/reliability.md "Non-finite
// numbers": a kernel may turn a NaN into a finite value, so outputs alone cannot show one).
Status check_finite_weights(const ModelFile& model, const std::string& what);
// A model made in memory from tensors (serialize_model, then parsed as a file would be).
Status model_from_tensors(const ModelConfig& cfg, const std::vector<ModelTensor>& tensors, HostModel* out);

struct HostPipeline {
  std::unique_ptr<Pipeline> pipe = std::make_unique<Pipeline>();  // ~100 KB of tables: not on the stack
  std::vector<uint8_t> arena;
};
// Plans, allocates the arena and inits. arena_bytes 0: exactly required_arena_bytes; else
// that many bytes, as a fixed ECU arena would be (too small is init's clear error).
Status make_pipeline(const ModelFile& model, const Rig& rig, const PipelineOptions& opts, HostPipeline* out,
                     size_t arena_bytes = 0);

// Copies an input frame set file (safetensors holding f32 'images' [n_cams, 3, H, W], as
// dt-init --inputs-out writes) into `input`, whose shape it must have.
Status load_input_images(const std::string& path, const TensorView& input);

// A camera_valid mask from the command line (dt-run, dt-vis --camera-valid): bit c set when
// camera c delivered the frame, no bit at or above the model's n_cams (Tokenizer::run would
// ignore such a bit; a typo should not pass as "all valid").
Status check_camera_valid(uint32_t camera_valid, const ModelConfig& cfg);

double now_seconds();  // monotonic

}  // namespace dtrt
