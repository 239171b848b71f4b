#include "host/token_shard.h"

#include <cmath>
#include <cstring>

#include "host/json.h"
#include "host/provenance.h"
#include "host/safetensors.h"
#include "runtime/kernels/quant_types.h"

namespace dtrt {

bool parse_shard_dtype(const std::string& name, DType* out) {
  if (name == "f32") *out = DType::kF32;
  else if (name == "bf16") *out = DType::kBF16;
  else if (name == "int8") *out = DType::kI8;
  else return false;
  return true;
}

const char* shard_dtype_name(DType t) {
  return t == DType::kF32 ? "f32" : t == DType::kBF16 ? "bf16" : t == DType::kI8 ? "int8" : "?";
}

void quantize_tokens_s8(const float* v, size_t n, int8_t* out, float* scale) {
  float m = 0.0f;
  for (size_t i = 0; i < n; ++i) m = std::max(m, std::fabs(v[i]));
  const float s = m > 0.0f ? m / 127.0f : 1.0f;
  for (size_t i = 0; i < n; ++i) {
    const float q = std::nearbyint(v[i] / s);
    out[i] = static_cast<int8_t>(std::max(-127.0f, std::min(127.0f, q)));
  }
  *scale = s;
}

namespace {

std::string json_array(const std::vector<std::string>& items) {
  JsonWriter j(0);  // one line
  j.begin_array();
  for (const std::string& s : items) j.value(s);
  return j.end_array().text();
}

// The tokens of every sample in the shard's dtype (a faulty sample's as zeros: its
// non-finite values would poison the int8 scale and mean nothing in any dtype).
std::vector<uint8_t> token_bytes(const std::vector<SampleTokens>& samples, DType dtype, std::vector<float>* scales) {
  const size_t n = samples[0].tokens.size(), es = dtype_traits(dtype).bytes;
  std::vector<uint8_t> out(samples.size() * n * es, 0);
  std::vector<float> zeros(n, 0.0f);
  for (size_t i = 0; i < samples.size(); ++i) {
    const float* v = samples[i].header.frame_ok ? samples[i].tokens.data() : zeros.data();
    uint8_t* dst = out.data() + i * n * es;
    if (dtype == DType::kF32) std::memcpy(dst, v, n * 4);
    if (dtype == DType::kBF16)
      for (size_t k = 0; k < n; ++k) {
        const uint16_t b = f32_to_bf16(v[k]);
        std::memcpy(dst + 2 * k, &b, 2);
      }
    if (dtype == DType::kI8) quantize_tokens_s8(v, n, reinterpret_cast<int8_t*>(dst), &(*scales)[i]);
  }
  return out;
}

Status check_alike(const std::vector<SampleTokens>& samples, const std::vector<std::string>& scenes, DType dtype) {
  if (samples.empty() || scenes.size() != samples.size())
    return make_status(StatusCode::kInvalidArgument, "token shard: no samples, or scenes not one per sample");
  if (dtype != DType::kF32 && dtype != DType::kBF16 && dtype != DType::kI8)
    return make_status(StatusCode::kInvalidArgument, "token shard: dtype must be f32, bf16 or int8");
  const SampleTokens& a = samples[0];
  for (const SampleTokens& s : samples)
    if (s.tokens.size() != a.tokens.size() || s.header.channels != a.header.channels ||
        s.provenance.n_cams != a.provenance.n_cams || s.tokens.size() != size_t{32} * 32 * a.header.channels)
      return make_status(StatusCode::kInvalidArgument, "token shard: samples of different shapes or cameras");
  return Status::Ok();
}

void add_metadata(SafetensorsWriter* w, const std::vector<SampleTokens>& samples,
                  const std::vector<std::string>& scenes, DType dtype, uint32_t shard_index) {
  const TokenProvenance& p = samples[0].provenance;
  std::vector<std::string> ids, rigs, cams;
  for (const SampleTokens& s : samples) ids.emplace_back(s.provenance.sample_id), rigs.push_back(sha256_text(s.provenance.rig_sha256));
  for (uint32_t c = 0; c < p.n_cams; ++c) cams.emplace_back(p.cams[c].name);
  w->set_metadata("format", kTokenShardFormat);
  w->set_metadata("shard", std::to_string(shard_index));
  w->set_metadata("dtype", shard_dtype_name(dtype));
  w->set_metadata("source", token_source_name(p.source));
  w->set_metadata("clock", token_clock_name(p.clock));
  w->set_metadata("precision", model_precision_name(p.precision));
  w->set_metadata("model_sha256", sha256_text(p.model_sha256));
  w->set_metadata("cameras", json_array(cams));
  w->set_metadata("samples", json_array(ids));
  w->set_metadata("scenes", json_array(scenes));
  w->set_metadata("rig_sha256", json_array(rigs));
}

}  // namespace

Status encode_token_shard(const std::vector<SampleTokens>& samples, const std::vector<std::string>& scenes,
                          DType dtype, uint32_t shard_index, std::vector<uint8_t>* out) {
  DTRT_RETURN_IF_ERROR(check_alike(samples, scenes, dtype));
  try {
    const int64_t n = static_cast<int64_t>(samples.size()), cams = samples[0].provenance.n_cams;
    const int64_t c_tok = samples[0].header.channels;
    std::vector<float> scales(samples.size(), 1.0f);
    const std::vector<uint8_t> tokens = token_bytes(samples, dtype, &scales);
    std::vector<int64_t> frame_id, capture, cam_ts;
    std::vector<uint8_t> valid, ok;
    for (const SampleTokens& s : samples) {
      frame_id.push_back(static_cast<int64_t>(s.header.frame_id));
      capture.push_back(static_cast<int64_t>(s.header.capture_timestamp_ns));
      for (int64_t c = 0; c < cams; ++c) cam_ts.push_back(static_cast<int64_t>(s.provenance.cams[c].timestamp_ns));
      valid.push_back(static_cast<uint8_t>(s.header.camera_valid));
      ok.push_back(static_cast<uint8_t>(s.header.frame_ok));
    }
    SafetensorsWriter w;
    w.add("tokens", dtype, {n, 32, 32, c_tok}, tokens.data(), tokens.size());
    if (dtype == DType::kI8) w.add("token_scale", DType::kF32, {n}, scales.data(), scales.size() * 4);
    w.add("frame_id", DType::kI64, {n}, frame_id.data(), frame_id.size() * 8);
    w.add("capture_timestamp_ns", DType::kI64, {n}, capture.data(), capture.size() * 8);
    w.add("camera_timestamp_ns", DType::kI64, {n, cams}, cam_ts.data(), cam_ts.size() * 8);
    w.add("camera_valid", DType::kU8, {n}, valid.data(), valid.size());
    w.add("frame_ok", DType::kU8, {n}, ok.data(), ok.size());
    add_metadata(&w, samples, scenes, dtype, shard_index);
    return w.serialize(out);
  } catch (const std::exception& e) {
    return make_status(StatusCode::kIoError, "token shard %u: %s", shard_index, e.what());
  }
}

}  // namespace dtrt
