// libFuzzer target: the shared-memory ring reader (firmware/token_sink.h ShmRingReader) on
// a segment made of the input: the header checks, then reads as a consumer would. Any
// copy it accepts must hold exactly the ring's payload size and a valid token header.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "firmware/token_sink.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::vector<uint64_t> words(size / 8 + 1);  // 8-byte aligned, as a mapping is, for the atomics
  uint8_t* seg = reinterpret_cast<uint8_t*>(words.data());
  if (size) std::memcpy(seg, data, size);
  dtrt::ShmRingReader r;
  if (!r.attach(seg, size).ok()) return 0;
  std::vector<uint8_t> out(dtrt::kTokenHeaderBytes + r.payload_bytes());
  uint64_t last = UINT64_MAX, torn = 0;
  bool got = false;
  if (r.read_latest(&last, out.data(), out.size(), &got, &torn).ok() && got) {
    dtrt::TokenFileHeader h;
    if (!dtrt::decode_token_header(out.data(), out.size(), &h).ok() || dtrt::token_payload_bytes(h) != r.payload_bytes())
      std::abort();  // the reader passed a slot that disagrees with its ring
  }
  (void)r.writer_stopped();
  (void)r.published();
  return 0;
}
