#include "host/provenance.h"

#include <cstring>

#include "host/rig_file.h"
#include "host/sha256.h"

namespace dtrt {

void model_file_sha256(const ModelFile& model, uint8_t out[32]) { sha256(model.bytes, model.size, out); }

ModelPrecision model_precision(const ModelFile& model) {
  bool i8 = false, bf16 = false;
  for (uint32_t i = 0; i < model.n_tensors; ++i) {
    i8 = i8 || model.table[i].dtype == static_cast<uint32_t>(DType::kI8);
    bf16 = bf16 || model.table[i].dtype == static_cast<uint32_t>(DType::kBF16);
  }
  return i8 ? ModelPrecision::kI8 : bf16 ? ModelPrecision::kBF16 : ModelPrecision::kF32;
}

void rig_sha256(const Rig& rig, uint8_t out[32]) {
  const std::string text = rig_to_json(rig);
  sha256(text.data(), text.size(), out);
}

std::string sha256_text(const uint8_t digest[32]) {
  char hex[65];
  sha256_hex(digest, hex);
  return hex;
}

Status set_sample_id(TokenProvenance* p, const std::string& id) {
  bool ok = !id.empty() && id.size() < sizeof p->sample_id;
  for (char c : id) ok = ok && c >= 0x20 && c <= 0x7e;
  if (!ok) return make_status(StatusCode::kInvalidArgument, "sample id must be 1..63 printable ASCII characters");
  std::memset(p->sample_id, 0, sizeof p->sample_id);
  std::memcpy(p->sample_id, id.data(), id.size());
  return Status::Ok();
}

void set_provenance_cameras(TokenProvenance* p, const Rig& rig) {
  p->n_cams = rig.n_cams;
  for (uint32_t c = 0; c < kMaxCams; ++c) {
    std::memset(p->cams[c].name, 0, sizeof p->cams[c].name);
    if (c >= rig.n_cams) {
      p->cams[c].timestamp_ns = 0;
      continue;
    }
    // A rig name may hold any byte (logs escape them); the file keeps printable ASCII.
    const size_t n = strnlen(rig.cams[c].name, sizeof p->cams[c].name - 1);
    for (size_t i = 0; i < n; ++i) {
      const char ch = rig.cams[c].name[i];
      p->cams[c].name[i] = ch >= 0x20 && ch <= 0x7e ? ch : '?';
    }
  }
}

}  // namespace dtrt
