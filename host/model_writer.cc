#include "host/model_writer.h"

#include <cstring>
#include <new>

#include "host/output_file.h"
#include "host/regular_file.h"

namespace dtrt {

Status serialize_model(const ModelConfig& cfg, const std::vector<ModelTensor>& tensors, std::vector<uint8_t>* out) {
  DTRT_RETURN_IF_ERROR(validate_config(cfg));
  if (tensors.empty() || tensors.size() > kDtmMaxTensors)
    return make_status(StatusCode::kInvalidArgument, "%zu tensors, must be 1..%u", tensors.size(), kDtmMaxTensors);
  auto al = [](uint64_t n) { return (n + 63) / 64 * 64; };
  const uint64_t table_offset = al(sizeof(DtmHeader) + sizeof(ModelConfig));
  const uint64_t data_offset = al(table_offset + tensors.size() * sizeof(DtmTensor));
  std::vector<DtmTensor> table(tensors.size());
  uint64_t cursor = 0;
  for (size_t i = 0; i < tensors.size(); ++i) {
    const ModelTensor& t = tensors[i];
    DtmTensor& e = table[i];
    std::memset(&e, 0, sizeof e);
    if (t.name.empty() || t.name.size() >= kDtmNameBytes)
      return make_status(StatusCode::kInvalidArgument, "tensor name '%s' empty or longer than %zu", t.name.c_str(),
                         kDtmNameBytes - 1);
    if (t.shape.empty() || t.shape.size() > kDtmMaxDims)
      return make_status(StatusCode::kInvalidArgument, "tensor '%s': %zu dims", t.name.c_str(), t.shape.size());
    std::memcpy(e.name, t.name.c_str(), t.name.size());
    e.dtype = static_cast<uint32_t>(t.dtype);
    e.ndim = static_cast<uint32_t>(t.shape.size());
    uint64_t numel = 1;
    for (size_t d = 0; d < t.shape.size(); ++d) e.shape[d] = t.shape[d], numel *= t.shape[d];
    e.nbytes = numel * dtype_traits(t.dtype).bytes;
    if (e.nbytes != t.data.size())
      return make_status(StatusCode::kInvalidArgument, "tensor '%s': %zu data bytes, shape needs %llu", t.name.c_str(),
                         t.data.size(), static_cast<unsigned long long>(e.nbytes));
    e.offset = cursor;
    cursor = al(cursor + e.nbytes);
    if (!t.scales.empty()) {
      e.flags = kDtmFlagPerChannelScales;
      e.n_scales = static_cast<uint32_t>(t.scales.size());
      e.scale_offset = cursor;
      cursor = al(cursor + t.scales.size() * sizeof(float));
    }
  }
  const uint64_t file_bytes = data_offset + cursor;
  out->assign(file_bytes, 0);
  DtmHeader h;
  std::memset(&h, 0, sizeof h);
  std::memcpy(h.magic, kDtmMagic, sizeof kDtmMagic);
  h.version = kDtmVersion;
  h.header_bytes = sizeof(DtmHeader);
  h.file_bytes = file_bytes;
  h.config_bytes = sizeof(ModelConfig);
  h.n_tensors = static_cast<uint32_t>(tensors.size());
  h.table_offset = table_offset;
  h.data_offset = data_offset;
  h.data_bytes = cursor;
  uint8_t* p = out->data();
  std::memcpy(p + sizeof(DtmHeader), &cfg, sizeof cfg);
  std::memcpy(p + table_offset, table.data(), table.size() * sizeof(DtmTensor));
  for (size_t i = 0; i < tensors.size(); ++i) {
    std::memcpy(p + data_offset + table[i].offset, tensors[i].data.data(), tensors[i].data.size());
    if (!tensors[i].scales.empty())
      std::memcpy(p + data_offset + table[i].scale_offset, tensors[i].scales.data(),
                  tensors[i].scales.size() * sizeof(float));
  }
  h.checksum = fnv1a64(p + sizeof(DtmHeader), file_bytes - sizeof(DtmHeader));
  std::memcpy(p, &h, sizeof h);
  return Status::Ok();
}

Status write_model_file(const std::string& path, const ModelConfig& cfg, const std::vector<ModelTensor>& tensors) {
  std::vector<uint8_t> bytes;
  DTRT_RETURN_IF_ERROR(serialize_model(cfg, tensors, &bytes));
  return write_whole_file(path, bytes.data(), bytes.size());
}

Status read_file_aligned(const std::string& path, AlignedBytes* out) {
  try {
    return read_regular_file_into(path, UINT64_MAX, "model file", [out](size_t n) {
      out->size = n;
      out->storage.assign(n + 64, 0);
      const uintptr_t base = reinterpret_cast<uintptr_t>(out->storage.data());
      out->data = out->storage.data() + ((64 - base % 64) % 64);
      return static_cast<void*>(out->data);
    });
  } catch (const std::bad_alloc&) {
    return make_status(StatusCode::kIoError, "cannot read '%s': out of memory", path.c_str());
  }
}

}  // namespace dtrt
