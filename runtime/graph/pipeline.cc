#include "runtime/graph/pipeline.h"

#include <cstring>

namespace dtrt {

const char* run_mode_name(RunMode m) { return m == RunMode::kFull ? "full" : "tokenize"; }

bool parse_run_mode(const char* name, RunMode* out) {
  if (std::strcmp(name, "tokenize") == 0) *out = RunMode::kTokenize;
  else if (std::strcmp(name, "full") == 0) *out = RunMode::kFull;
  else return false;
  return true;
}

namespace {
TokenizerOptions tok_options(const PipelineOptions& o, size_t min_planned) {
  TokenizerOptions t = o.tokenizer;
  t.keep_stages = o.keep_stages;
  t.min_planned_bytes = min_planned;
  t.parallel = o.parallel;
  t.kernels = o.kernels;
  return t;
}

DecoderOptions dec_options(const PipelineOptions& o) {
  DecoderOptions d = o.decoder;
  d.kernels = o.kernels;
  d.parallel = o.parallel;
  return d;
}
}  // namespace

Status Pipeline::plan(const ModelConfig& cfg, const PipelineOptions& opts) {
  ready_ = false;
  opts_ = opts;
  summary_ = PipelineSummary();
  DTRT_RETURN_IF_ERROR(tok_.plan(cfg, tok_options(opts, 0)));
  summary_.tokenizer_planned = tok_.summary().planned_bytes;
  summary_.tokenizer_persistent = tok_.summary().persistent_bytes;
  if (opts.mode == RunMode::kTokenize) {
    summary_.planned = summary_.tokenizer_planned;
    summary_.lower_bound = tok_.summary().lower_bound;
    summary_.arena_bytes = tok_.required_arena_bytes();
    tok_sub_bytes_ = summary_.arena_bytes;
    return Status::Ok();
  }
  DTRT_RETURN_IF_ERROR(dec_.plan(cfg, dec_options(opts)));
  summary_.decoder_planned = dec_.planned_bytes();
  summary_.decoder_persistent = dec_.persistent_bytes();
  // Shared: the decoder's buffers start at the same base as the tokenizer's. Kept stages:
  // side by side.
  dec_offset_ = opts.keep_stages ? align_up(summary_.tokenizer_planned) : 0;
  const size_t dec_end = dec_offset_ + summary_.decoder_planned;
  summary_.planned = dec_end > summary_.tokenizer_planned ? dec_end : summary_.tokenizer_planned;
  DTRT_RETURN_IF_ERROR(tok_.plan(cfg, tok_options(opts, summary_.planned)));
  tok_sub_bytes_ = tok_.required_arena_bytes();
  const size_t tok_lb = tok_.summary().lower_bound, dec_lb = dec_.lower_bound();
  summary_.lower_bound = (tok_lb > dec_lb ? tok_lb : dec_lb) + summary_.decoder_persistent;
  summary_.arena_bytes = tok_sub_bytes_ + Arena::bytes_needed(0, summary_.decoder_persistent);
  return Status::Ok();
}

Status Pipeline::init(const ModelFile& model, const Rig& rig, uint8_t* arena, size_t arena_bytes,
                      const PipelineOptions& opts) {
  ready_ = false;
  if (model.header == nullptr) return make_status(StatusCode::kInvalidArgument, "model file not parsed");
  DTRT_RETURN_IF_ERROR(plan(model.config, opts));
  if (arena == nullptr || arena_bytes < summary_.arena_bytes)
    return make_status(StatusCode::kArenaTooSmall, "arena is %zu bytes, this model and rig need %zu in %s mode",
                       arena_bytes, summary_.arena_bytes, run_mode_name(opts.mode));
  const size_t tok_bytes = opts.mode == RunMode::kTokenize ? arena_bytes : tok_sub_bytes_;
  DTRT_RETURN_IF_ERROR(tok_.init(model, rig, arena, tok_bytes, tok_options(opts, opts.mode == RunMode::kFull ? summary_.planned : 0)));
  if (opts.mode == RunMode::kFull) {
    uint8_t* planned = tok_.arena().planned_base() + dec_offset_;
    DTRT_RETURN_IF_ERROR(dec_.init_shared(model, rig, planned, summary_.planned - dec_offset_, arena + tok_sub_bytes_,
                                          arena_bytes - tok_sub_bytes_, dec_options(opts)));
  }
  ready_ = true;
  return Status::Ok();
}

Status Pipeline::run(uint32_t camera_valid) {
  if (!ready_) return make_status(StatusCode::kInvalidArgument, "run() before a successful init()");
  DTRT_RETURN_IF_ERROR(tok_.run(camera_valid));
  if (opts_.mode == RunMode::kTokenize) return Status::Ok();
  const TensorView t = tok_.scene_tokens();
  std::memcpy(dec_.scene_input().data, t.data, t.nbytes());
  DTRT_RETURN_IF_ERROR(dec_.run());
  if (!tok_.arena().canaries_intact())
    return make_status(StatusCode::kInternal, "arena guard bytes overwritten by the decoder");
  return Status::Ok();
}

TensorView Pipeline::scene_tokens() const {
  return opts_.mode == RunMode::kFull ? dec_.scene_input() : tok_.scene_tokens();
}

}  // namespace dtrt
