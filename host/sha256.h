// SHA-256 (FIPS 180-4): the hash that names a model file and a rig in every token file's
// provenance (docs/datasets.md "Why SHA-256"). Anyone can recompute it with `sha256sum`,
// and unlike the model file's FNV-1a checksum (a guard against corruption) it is collision
// resistant, so one hash names one model across every run that produced tokens. Plain code:
// no allocation, no exceptions.
#pragma once
#include <cstddef>
#include <cstdint>

namespace dtrt {

class Sha256 {
 public:
  Sha256();
  void update(const void* data, size_t n);
  void final(uint8_t digest[32]);  // the object is spent afterwards

 private:
  void block(const uint8_t* p);
  uint32_t h_[8];
  uint8_t buf_[64];
  size_t fill_ = 0;
  uint64_t bits_ = 0;
};

void sha256(const void* data, size_t n, uint8_t digest[32]);
// 64 lowercase hex digits and a NUL into out[65].
void sha256_hex(const uint8_t digest[32], char out[65]);

}  // namespace dtrt
