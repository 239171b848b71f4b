#include "host/dataset_tokenizer.h"

#include <cmath>
#include <cstring>

#include "host/provenance.h"

namespace dtrt {

Status DatasetTokenizer::open(const std::string& model_path, const DatasetTokenizerOptions& opts) {
  opts_ = opts;
  DTRT_RETURN_IF_ERROR(load_model(model_path, &model_));
  model_file_sha256(model_.file, model_hash_);
  precision_ = model_precision(model_.file);
  pool_ = std::make_unique<ThreadPool>(opts.threads);
  popts_.kernels = opts_.kernels.c_str();
  popts_.parallel = pool_->parallel();
  const ModelConfig& c = model_.file.config;
  staging_.assign(static_cast<size_t>(c.n_cams) * 3 * c.img_h * c.img_w, 0.0f);
  pipe_.forget();
  return Status::Ok();
}

Status DatasetTokenizer::load(const NuScenesIndex& dataset, size_t index, Rig* rig) {
  return load_into(dataset, index, staging_.data(), rig);
}

Status DatasetTokenizer::load_into(const NuScenesIndex& dataset, size_t index, float* input, Rig* rig) const {
  if (index >= dataset.samples.size()) return make_status(StatusCode::kInvalidArgument, "sample %zu of %zu", index, dataset.samples.size());
  const ModelConfig& c = model_.file.config;
  const NuScenesSample& s = dataset.samples[index];
  if (s.cams.size() != c.n_cams)
    return make_status(StatusCode::kBadRig, "sample %s: %zu cameras, the model takes %u", s.token.c_str(), s.cams.size(), c.n_cams);
  const char* kernels = opts_.kernels == "auto" ? nullptr : opts_.kernels.c_str();
  return load_nuscenes_frames(dataset, s, c.img_w, c.img_h, kernels, input, rig);
}

Status DatasetTokenizer::tokenize(const NuScenesIndex& dataset, size_t index, SampleTokens* out) {
  Rig rig;
  DTRT_RETURN_IF_ERROR(load(dataset, index, &rig));
  return run_loaded(dataset, index, staging_.data(), rig, out);
}

Status DatasetTokenizer::run_loaded(const NuScenesIndex& dataset, size_t index, const float* input, const Rig& rig,
                                    SampleTokens* out) {
  if (index >= dataset.samples.size()) return make_status(StatusCode::kInvalidArgument, "sample %zu of %zu", index, dataset.samples.size());
  DTRT_RETURN_IF_ERROR(pipe_.use(model_.file, rig, popts_));
  const TensorView in = pipe_.pipe()->input();
  std::memcpy(in.data, input, staging_.size() * sizeof(float));
  DTRT_RETURN_IF_ERROR(pipe_.pipe()->run());
  const TensorView t = pipe_.pipe()->scene_tokens();
  out->tokens.assign(t.f32(), t.f32() + t.numel());
  bool finite = true;
  for (float v : out->tokens) finite = finite && std::isfinite(v);

  const NuScenesSample& s = dataset.samples[index];
  TokenFileHeader h;
  h.frame_id = index;
  h.camera_valid = (1u << s.cams.size()) - 1;
  h.channels = model_.file.config.c_tok;
  h.frame_ok = finite ? 1 : 0;
  TokenProvenance p;
  p.source = static_cast<uint32_t>(TokenSource::kDataset);
  p.clock = static_cast<uint32_t>(TokenClock::kUnixEpoch);
  p.precision = static_cast<uint32_t>(precision_);
  DTRT_RETURN_IF_ERROR(set_sample_id(&p, s.token));
  set_provenance_cameras(&p, rig);
  uint64_t oldest = UINT64_MAX;
  for (size_t c = 0; c < s.cams.size(); ++c) {
    p.cams[c].timestamp_ns = s.cams[c].timestamp_us * 1000;  // nuScenes: microseconds since the Unix epoch
    oldest = std::min(oldest, p.cams[c].timestamp_ns);
  }
  h.capture_timestamp_ns = oldest;
  std::memcpy(p.model_sha256, model_hash_, 32);
  std::memcpy(p.rig_sha256, pipe_.rig_sha256(), 32);
  DTRT_RETURN_IF_ERROR(validate_token_provenance(p, h.camera_valid));
  mark_token_provenance(&h);
  out->header = h, out->provenance = p, out->rig = rig;
  return Status::Ok();
}

}  // namespace dtrt
