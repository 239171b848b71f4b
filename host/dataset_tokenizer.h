// Tokenising a nuScenes-layout dataset sample by sample (docs/datasets.md): the library
// behind dt-tokenize-dataset, made to be called as well from a Python binding or a batch
// runner. One model, one Pipeline and arena for the whole run; the rig of each sample comes
// from its calibration (host/nuscenes_dataset.h) and the Pipeline is initialised again,
// in the same arena, only when the rig changes (nuScenes calibrates per log, so once per
// scene). Every result carries its provenance (host/token_header.h TokenProvenance).
// Host code.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "host/host_runtime.h"
#include "host/nuscenes_dataset.h"
#include "host/rig_pipeline.h"
#include "host/thread_pool.h"
#include "host/token_header.h"

namespace dtrt {

struct DatasetTokenizerOptions {
  int threads = 1;                // the tokenizer's worker threads
  std::string kernels = "auto";   // kernel set of the tokenizer and the preprocessing
};

struct SampleTokens {
  TokenFileHeader header;      // frame_id = the sample's index in the dataset order, capture time = oldest camera
  TokenProvenance provenance;  // sample token, per-camera names and timestamps, model and rig hashes
  Rig rig;                     // the rig at the model input the tokens were made with
  std::vector<float> tokens;   // [32][32][c_tok]
};

class DatasetTokenizer {
 public:
  Status open(const std::string& model_path, const DatasetTokenizerOptions& opts);
  const ModelConfig& config() const { return model_.file.config; }
  const uint8_t* model_sha256() const { return model_hash_; }
  ModelPrecision precision() const { return precision_; }
  int rig_changes() const { return pipe_.inits(); }  // Pipeline inits so far

  // Loads sample `index` of the dataset order (images, rig) and tokenises it. Errors name
  // the file (an image missing or not a JPEG); the tokenizer is left usable for the next.
  Status tokenize(const NuScenesIndex& dataset, size_t index, SampleTokens* out);
  // The frame set only (what --check runs): images into the model input, the rig.
  Status load(const NuScenesIndex& dataset, size_t index, Rig* rig);

  // The two halves of tokenize, so that the next sample's JPEGs are decoded while this one
  // is tokenised (host/token_dataset.cc). load_into touches only `input` and `rig` (safe on
  // another thread while run_loaded runs); input holds input_floats() values.
  size_t input_floats() const { return staging_.size(); }
  Status load_into(const NuScenesIndex& dataset, size_t index, float* input, Rig* rig) const;
  Status run_loaded(const NuScenesIndex& dataset, size_t index, const float* input, const Rig& rig, SampleTokens* out);

 private:
  HostModel model_;
  DatasetTokenizerOptions opts_;
  std::unique_ptr<ThreadPool> pool_;
  PipelineOptions popts_;
  RigPipeline pipe_;
  std::vector<float> staging_;  // [n_cams][3][H][W]: the images before the Pipeline is (re)initialised
  uint8_t model_hash_[32] = {};
  ModelPrecision precision_ = ModelPrecision::kF32;
};

}  // namespace dtrt
