// The runtime's top level: the tokenizer alone (`tokenize` mode, the default and the fast
// path) or the tokenizer followed by the decoder and its heads (`full` mode), chosen at
// init. The arena plan covers only what the mode needs: in tokenize mode it is exactly the
// Tokenizer's; in full mode the decoder's planned buffers reuse the tokenizer's planned
// region (they are live only after the tokenizer's frame), so the arena grows by the
// decoder's persistent data and by max(0, decoder planned − tokenizer planned).
//
// The one entry point of the runtime: every program runs the model through it (drivetok,
// the ECU image, the host tools); the Tokenizer and the Decoder are its parts.
//
//   static Pipeline pipe;
//   PipelineOptions o; o.mode = RunMode::kFull; o.parallel = pool.parallel(); o.kernels = "auto";
//   pipe.plan(cfg, o);  n = pipe.required_arena_bytes();
//   pipe.init(model, rig, arena, n, o);
//   fill pipe.input() [n_cams][3][H][W];  pipe.run(camera_valid);
//   read pipe.scene_tokens(), pipe.decoder().output(Decoder::kOutOccupancy), …
//
// Arena layout in full mode (one caller buffer):
//   [tokenizer sub-arena: guard | planned region, max(tok, dec) | guard | tok persistent | guard]
//   [decoder sub-arena:   guard | dec persistent (scene-token copy, view tokens, tiles…) | guard]
// With keep_stages the two planned regions are placed side by side instead, so the
// tokenizer's stage outputs survive the decoder.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/graph/decoder.h"
#include "runtime/graph/tokenizer.h"

namespace dtrt {

enum class RunMode : uint8_t { kTokenize = 0, kFull = 1 };
const char* run_mode_name(RunMode m);                 // "tokenize", "full"
bool parse_run_mode(const char* name, RunMode* out);  // false for an unknown name

struct PipelineOptions {
  RunMode mode = RunMode::kTokenize;
  // Worker threads: a pool made once by the caller (host/thread_pool.h); null: the calling
  // thread. Both graphs split their nodes over it (the decoder: block row chunks and heads,
  // the view heads' cameras; the occupancy head runs on the calling thread).
  const Parallel* parallel = nullptr;
  // Kernel set of both graphs (runtime/kernels/dispatch.h): null or "auto" for the best this
  // CPU runs, or a set by name: "scalar", "avx2", "avx512", "neon", "dotprod", "i8mm", "bf16"
  // (init fails if it cannot run here).
  const char* kernels = nullptr;
  bool keep_stages = false;  // keep the tokenizer's stage outputs (golden tests, debugging)
  // The tokenizer's other options (observer, node_hook, …). Its keep_stages, parallel,
  // kernels and min_planned_bytes are set by the pipeline from the fields above.
  TokenizerOptions tokenizer;
  DecoderOptions decoder;  // attn_tile, …; its kernels and parallel are set from the fields above
};

struct PipelineSummary {
  size_t tokenizer_planned = 0, tokenizer_persistent = 0;
  size_t decoder_planned = 0, decoder_persistent = 0;  // 0 in tokenize mode
  size_t planned = 0;      // the shared planned region
  size_t lower_bound = 0;  // max of the two graphs' largest live sets (plus the decoder's persistent data in full mode)
  size_t arena_bytes = 0;  // what required_arena_bytes() returns
};

class Pipeline {
 public:
  Status plan(const ModelConfig& cfg, const PipelineOptions& opts);
  size_t required_arena_bytes() const { return summary_.arena_bytes; }
  const PipelineSummary& summary() const { return summary_; }

  Status init(const ModelFile& model, const Rig& rig, uint8_t* arena, size_t arena_bytes, const PipelineOptions& opts);

  TensorView input() const { return tok_.input(); }  // [n_cams, 3, img_h, img_w]
  // One frame: the tokenizer, then (full mode) the decoder on its scene tokens.
  Status run(uint32_t camera_valid = 0xffffffffu);
  // [32, 32, c_tok]; in full mode the decoder's copy (the tokenizer's buffer is reused).
  TensorView scene_tokens() const;

  RunMode mode() const { return opts_.mode; }
  const Tokenizer& tokenizer() const { return tok_; }
  const Decoder& decoder() const { return dec_; }

 private:
  PipelineOptions opts_{};
  PipelineSummary summary_{};
  size_t tok_sub_bytes_ = 0, dec_offset_ = 0;
  bool ready_ = false;
  Tokenizer tok_;
  Decoder dec_;
};

}  // namespace dtrt
