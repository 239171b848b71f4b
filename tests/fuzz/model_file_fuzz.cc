// libFuzzer target: the runtime's model-file reader (parse_model_file, then binding the
// weights). Half of the inputs get their checksum fixed up first, so that mutations reach
// the field checks behind it. Any accepted file must keep every payload inside the bytes.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "runtime/core/model_file.h"
#include "runtime/graph/weights.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::vector<uint8_t> storage(size + 64);
  uint8_t* buf = storage.data() + (64 - reinterpret_cast<uintptr_t>(storage.data()) % 64) % 64;
  if (size) std::memcpy(buf, data, size);
  if (size > sizeof(dtrt::DtmHeader) && (data[size - 1] & 1)) {
    const uint64_t sum = dtrt::fnv1a64(buf + sizeof(dtrt::DtmHeader), size - sizeof(dtrt::DtmHeader));
    std::memcpy(buf + offsetof(dtrt::DtmHeader, checksum), &sum, sizeof sum);
  }
  dtrt::ModelFile m;
  if (!dtrt::parse_model_file(buf, size, &m).ok()) return 0;
  for (uint32_t i = 0; i < m.n_tensors; ++i) {
    const dtrt::DtmTensor& t = m.table[i];
    const uint8_t* p = static_cast<const uint8_t*>(m.payload(t));
    if (p < buf || p + t.nbytes > buf + size) std::abort();  // the reader let a payload escape
  }
  static dtrt::TokenizerWeights w;
  (void)dtrt::bind_from_model(m, &w);
  return 0;
}
