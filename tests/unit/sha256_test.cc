// SHA-256 against the FIPS 180-2 examples and a million 'a's (streamed in odd pieces, so
// the buffering across block boundaries is exercised).
#include <gtest/gtest.h>

#include <string>

#include "host/sha256.h"

namespace dtrt {
namespace {

std::string hex_of(const std::string& s) {
  uint8_t d[32];
  sha256(s.data(), s.size(), d);
  char h[65];
  sha256_hex(d, h);
  return h;
}

TEST(Sha256, FipsExamples) {
  EXPECT_EQ(hex_of(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(hex_of("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(hex_of("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

TEST(Sha256, MillionAsInOddPieces) {
  const std::string chunk(997, 'a');
  Sha256 s;
  size_t left = 1000000;
  while (left) {
    const size_t n = left < chunk.size() ? left : chunk.size();
    s.update(chunk.data(), n);
    left -= n;
  }
  uint8_t d[32];
  s.final(d);
  char h[65];
  sha256_hex(d, h);
  EXPECT_STREQ(h, "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

}  // namespace
}  // namespace dtrt
