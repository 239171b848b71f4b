// The int8 attention head's fused kernels (KernelSet::attention_s8 other than the
// composite; today x86-avx512's, runtime/kernels/x86/attention_s8_avx512.cc) against the
// composite over the same set's row kernels, bit for bit, and against the reference
// (ref::attention_head_s8) within the composite's tolerance. The class of input: every
// tail of the 4- and 16-wide packings in keys, channels and query tiles (nk, hd, nq from 1
// to past a block of 64), strides that are not multiples of anything, an unaligned scratch
// filled with garbage and fenced, all-zero keys, value channels and query blocks, outlier
// rows, and scores that are not finite.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "host/seeded_init.h"
#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/ref/attention.h"
#include "tests/unit/aligned_buffer.h"

namespace dtrt {
namespace {

// The sets whose attention_s8 is not the composite: the kernels under test here.
std::vector<const kern::KernelSet*> fused_sets() {
  const kern::KernelSet* all[kern::kMaxKernelSets];
  const int n = kern::available_kernels(all, kern::kMaxKernelSets);
  std::vector<const kern::KernelSet*> out;
  for (int i = 0; i < n; ++i)
    if (all[i]->attention_s8 != kern::attention_s8_composite) out.push_back(all[i]);
  return out;
}

// q, k and v of one head read in place from rows of [q | k | v | pad] (as the ViT's qkv
// buffer), the whole buffer starting one float past an aligned address.
struct Head {
  int64_t nq, nk, hd, ld;
  std::vector<float> buf;
  const float* q() const { return buf.data() + 1; }
  const float* k() const { return buf.data() + 1 + hd; }
  const float* v() const { return buf.data() + 1 + 2 * hd; }
  float* at(int64_t row, int part, int64_t d) { return buf.data() + 1 + row * ld + part * hd + d; }
};

Head make_head(SplitMix64* r, int64_t nq, int64_t nk, int64_t hd) {
  Head h{nq, nk, hd, 3 * hd + 5, {}};
  const int64_t rows = nq > nk ? nq : nk;
  h.buf.resize(static_cast<size_t>(rows * h.ld + 2));
  for (float& x : h.buf) x = r->uniform(-2.0f, 2.0f);
  return h;
}

// The fused head writes its output rows (ldo = hd + 3, the gaps fenced with a sentinel)
// from a scratch one byte past an aligned address, filled with garbage and fenced after
// attention_s8_scratch_bytes.
std::vector<float> run_fused(const kern::KernelSet& ks, const Head& h, float scale) {
  const int64_t ldo = h.hd + 3;
  std::vector<float> out(static_cast<size_t>(h.nq * ldo), 7.0f);
  const size_t bytes = kern::attention_s8_scratch_bytes(h.nk, h.hd);
  AlignedBuffer scratch(bytes + 1 + 256);
  uint8_t* s = static_cast<uint8_t*>(scratch.p) + 1;
  std::memset(s, 0xa5, bytes + 256);
  ks.attention_s8(ks, h.q(), h.ld, h.k(), h.ld, h.v(), h.ld, h.nq, h.nk, h.hd, scale, s, out.data(), ldo);
  for (size_t i = 0; i < 256; ++i) EXPECT_EQ(s[bytes + i], 0xa5) << "scratch written past its size, byte " << i;
  for (int64_t i = 0; i < h.nq; ++i)
    for (int64_t d = h.hd; d < ldo; ++d) EXPECT_EQ(out[i * ldo + d], 7.0f) << "wrote past hd";
  return out;
}

std::vector<float> run_composite(const kern::KernelSet& ks, const Head& h, float scale) {
  const int64_t ldo = h.hd + 3;
  std::vector<float> out(static_cast<size_t>(h.nq * ldo), 7.0f);
  AlignedBuffer scratch(kern::attention_s8_scratch_bytes(h.nk, h.hd));
  kern::attention_s8_composite(ks, h.q(), h.ld, h.k(), h.ld, h.v(), h.ld, h.nq, h.nk, h.hd, scale, scratch.p,
                               out.data(), ldo);
  return out;
}

std::vector<float> run_reference(const Head& h, float scale) {
  const int64_t ldo = h.hd + 3;
  std::vector<float> out(static_cast<size_t>(h.nq * ldo), 7.0f);
  std::vector<float> sc(static_cast<size_t>(2 * h.nk + h.hd + (2 * h.nk * h.hd + 3) / 4));
  ref::attention_head_s8(h.q(), h.ld, h.k(), h.ld, h.v(), h.ld, h.nq, h.nk, h.hd, scale, sc.data(), out.data(),
                         ldo);
  return out;
}

// Bit for bit (NaN included), over the hd values of each row.
void expect_same_bits(const std::vector<float>& a, const std::vector<float>& b, const Head& h, const char* what) {
  const int64_t ldo = h.hd + 3;
  for (int64_t i = 0; i < h.nq; ++i)
    for (int64_t d = 0; d < h.hd; ++d) {
      uint32_t x, y;
      std::memcpy(&x, &a[i * ldo + d], 4);
      std::memcpy(&y, &b[i * ldo + d], 4);
      ASSERT_EQ(x, y) << what << ": nq " << h.nq << " nk " << h.nk << " hd " << h.hd << ", row " << i << " channel "
                      << d << ": " << a[i * ldo + d] << " vs " << b[i * ldo + d];
    }
}

TEST(AttentionS8Fused, EqualsTheCompositeOnEveryTail) {
  const std::vector<const kern::KernelSet*> sets = fused_sets();
  if (sets.empty()) GTEST_SKIP() << "no set with a fused int8 attention on this CPU";
  SplitMix64 r{41};
  int cases = 0;
  for (int64_t nk : {1, 2, 3, 4, 5, 15, 16, 17, 31, 33, 63, 64, 65, 100, 257})
    for (int64_t hd : {1, 3, 4, 5, 15, 16, 17, 33, 48, 64, 65, 80, 128})
      for (int64_t nq : {1, 7, 70}) {
        Head h = make_head(&r, nq, nk, hd);
        if (nk > 2)
          for (int64_t d = 0; d < hd; ++d) *h.at(1, 1, d) = 0.0f;  // an all-zero key
        if (hd > 2)
          for (int64_t j = 0; j < nk; ++j) *h.at(j, 2, 1) = 0.0f;  // an all-zero value channel
        if (nq > 3) *h.at(2, 0, 0) = 300.0f;                       // an outlier query
        for (const kern::KernelSet* ks : sets)
          expect_same_bits(run_fused(*ks, h, 0.17f), run_composite(*ks, h, 0.17f), h, ks->name);
        ++cases;
      }
  std::printf("[ s8 fused ] %d shapes bit-exact with the composite\n", cases);
}

// The ViT's own shape (ecu: 709 tokens of hd 64), a negative-free but large scale, and the
// reference's tolerance: the vector exp may move an e·127 across a rounding boundary.
TEST(AttentionS8Fused, MatchesTheReferenceAtTheVitShape) {
  const std::vector<const kern::KernelSet*> sets = fused_sets();
  if (sets.empty()) GTEST_SKIP() << "no set with a fused int8 attention on this CPU";
  SplitMix64 r{42};
  for (float scale : {0.125f, 1.0f}) {
    const Head h = make_head(&r, 709, 709, 64);
    const std::vector<float> want = run_reference(h, scale);
    for (const kern::KernelSet* ks : sets) {
      const std::vector<float> got = run_fused(*ks, h, scale);
      expect_same_bits(got, run_composite(*ks, h, scale), h, ks->name);
      for (int64_t i = 0; i < h.nq; ++i)
        for (int64_t d = 0; d < h.hd; ++d)
          ASSERT_NEAR(got[i * 67 + d], want[i * 67 + d], 0.02f * 2.0f) << ks->name << " row " << i << " ch " << d;
    }
  }
}

// Zero queries (sq = 1), zero values (outputs 0), and a NaN key: the scores of every row
// are then NaN at that key, the composite's rounding decides, and the fused kernel must
// decide alike (no NaN may come out where the composite gives a number).
TEST(AttentionS8Fused, DegenerateInputsAsTheComposite) {
  const std::vector<const kern::KernelSet*> sets = fused_sets();
  if (sets.empty()) GTEST_SKIP() << "no set with a fused int8 attention on this CPU";
  SplitMix64 r{43};
  for (int c = 0; c < 4; ++c) {
    Head h = make_head(&r, 70, 37, 20);
    for (int64_t i = 0; i < (c == 0 ? 64 : 0); ++i)
      for (int64_t d = 0; d < h.hd; ++d) *h.at(i, 0, d) = 0.0f;  // the first query block all zero
    for (int64_t j = 0; j < (c == 1 ? h.nk : 0); ++j)
      for (int64_t d = 0; d < h.hd; ++d) *h.at(j, 2, d) = 0.0f;  // every value 0
    if (c == 2) *h.at(5, 1, 3) = NAN;
    if (c == 3) *h.at(0, 1, 0) = NAN;  // the first key: where the reference's row maximum starts
    for (const kern::KernelSet* ks : sets) {
      const std::vector<float> got = run_fused(*ks, h, 0.17f);
      expect_same_bits(got, run_composite(*ks, h, 0.17f), h, ks->name);
      if (c != 1) continue;
      for (int64_t i = 0; i < h.nq; ++i)
        for (int64_t d = 0; d < h.hd; ++d) ASSERT_EQ(got[i * (h.hd + 3) + d], 0.0f);
    }
  }
}

TEST(AttentionS8Fused, NoKeysOrNoChannelsGiveZeros) {
  const std::vector<const kern::KernelSet*> sets = fused_sets();
  if (sets.empty()) GTEST_SKIP() << "no set with a fused int8 attention on this CPU";
  SplitMix64 r{44};
  for (const kern::KernelSet* ks : sets) {
    const Head h = make_head(&r, 9, 0, 16);
    const std::vector<float> got = run_fused(*ks, h, 0.25f);
    for (int64_t i = 0; i < h.nq; ++i)
      for (int64_t d = 0; d < h.hd; ++d) ASSERT_EQ(got[i * 19 + d], 0.0f);
    const Head none = make_head(&r, 0, 5, 16);  // no queries: nothing written, nothing read
    EXPECT_TRUE(run_fused(*ks, none, 0.25f).empty());
  }
}

// --- Over operands quantised beforehand (KernelSet::attention_s8_prequantized: the decoder's
// masked attention) ----------------------------------------------------------------------------

std::vector<const kern::KernelSet*> fused_prequantized_sets() {
  const kern::KernelSet* all[kern::kMaxKernelSets];
  const int n = kern::available_kernels(all, kern::kMaxKernelSets);
  std::vector<const kern::KernelSet*> out;
  for (int i = 0; i < n; ++i)
    if (all[i]->attention_s8_prequantized != kern::attention_s8_prequantized_composite) out.push_back(all[i]);
  return out;
}

// Keys per row and values per channel quantised as the decoder does (ref::quantize_rows_s8,
// ref::quantize_value_channels_s8 into Vᵀ), the ones row under the values.
struct Quantized {
  int64_t n, hd;
  std::vector<int8_t> kq, vt;
  std::vector<float> sk, sv;
  std::vector<int32_t> ksum, vsum;
};
Quantized quantize_head(const Head& h) {
  const int64_t n = h.nk, hd = h.hd;
  Quantized z{n, hd, std::vector<int8_t>(n * hd), std::vector<int8_t>((hd + 1) * n), std::vector<float>(n),
              std::vector<float>(hd + 1), std::vector<int32_t>(n), std::vector<int32_t>(hd + 1)};
  ref::quantize_rows_s8(h.k(), n, hd, h.ld, z.kq.data(), hd, z.sk.data());
  ref::weight_row_sums_s8(z.kq.data(), n, hd, z.ksum.data());
  ref::quantize_value_channels_s8(h.v(), h.ld, n, hd, z.vt.data(), 1, n, z.sv.data());
  for (int64_t j = 0; j < n; ++j) z.vt[hd * n + j] = 1;
  z.sv[hd] = 1.0f;
  ref::weight_row_sums_s8(z.vt.data(), hd + 1, n, z.vsum.data());
  return z;
}

// Two calls on one scratch (garbage-filled, one byte off its alignment, fenced): the second
// with prepare = false and other queries, as the decoder's tiles of one token group.
// give_sums false: null row sums, as the decoder passes them.
std::vector<float> run_prequantized(const kern::KernelSet& ks, bool composite, const Head& h, const Quantized& z,
                                    const Head& h2, float scale, bool give_sums = true) {
  const int64_t ldo = h.hd + 3;
  std::vector<float> out(static_cast<size_t>((h.nq + h2.nq) * ldo), 7.0f);
  const size_t bytes = kern::attention_s8_prequantized_scratch_bytes(z.n, z.hd);
  AlignedBuffer scratch(bytes + 1 + 256);
  uint8_t* s = static_cast<uint8_t*>(scratch.p) + 1;
  std::memset(s, 0xa5, bytes + 256);
  auto fn = composite ? kern::attention_s8_prequantized_composite : ks.attention_s8_prequantized;
  const int32_t* ksum = give_sums ? z.ksum.data() : nullptr;
  const int32_t* vsum = give_sums ? z.vsum.data() : nullptr;
  fn(ks, h.q(), h.ld, h.nq, z.kq.data(), z.sk.data(), ksum, z.vt.data(), z.sv.data(), vsum, z.n, z.hd, scale, true, s,
     out.data(), ldo);
  fn(ks, h2.q(), h2.ld, h2.nq, z.kq.data(), z.sk.data(), ksum, z.vt.data(), z.sv.data(), vsum, z.n, z.hd, scale, false,
     s, out.data() + h.nq * ldo, ldo);
  for (size_t i = 0; i < 256; ++i) EXPECT_EQ(s[bytes + i], 0xa5) << "scratch written past its size, byte " << i;
  for (int64_t i = 0; i < h.nq + h2.nq; ++i)
    for (int64_t d = h.hd; d < ldo; ++d) EXPECT_EQ(out[i * ldo + d], 7.0f) << "wrote past hd";
  return out;
}

TEST(AttentionS8Prequantized, FusedEqualsTheCompositeOnEveryTail) {
  const auto sets = fused_prequantized_sets();
  if (sets.empty()) GTEST_SKIP() << "no fused int8 attention over quantised operands in this build / on this CPU";
  SplitMix64 r{71};
  int shapes = 0;
  for (const kern::KernelSet* ks : sets)
    for (int64_t n : {1, 2, 3, 4, 5, 15, 16, 17, 33, 64, 65, 130, 517, 1030, 2049})
      for (int64_t hd : {1, 3, 4, 16, 17, 32, 64})
        for (int64_t nq : {1, 6, 7, 64, 65}) {
          const Head h = make_head(&r, nq, n, hd), h2 = make_head(&r, nq + 1, n, hd);
          const Quantized z = quantize_head(h);
          const std::vector<float> a = run_prequantized(*ks, true, h, z, h2, 0.17f);
          const std::vector<float> b = run_prequantized(*ks, false, h, z, h2, 0.17f);
          ASSERT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(float)))
              << ks->name << " n " << n << " hd " << hd << " nq " << nq;
          ++shapes;
        }
  std::printf("[ s8 prequantized ] %d shapes bit-exact\n", shapes);
}

// Without row sums (the decoder passes none) the composite finds them itself on `prepare`
// and keeps them for the next call on the same scratch: the same bits as with them given.
TEST(AttentionS8Prequantized, CompositeWithoutRowSumsEqualsItWithThem) {
  const kern::KernelSet* all[kern::kMaxKernelSets];
  const int n_sets = kern::available_kernels(all, kern::kMaxKernelSets);
  SplitMix64 r{72};
  for (int s = 0; s < n_sets; ++s)
    for (int64_t n : {1, 5, 17, 130})
      for (int64_t hd : {3, 16, 64}) {
        const Head h = make_head(&r, 7, n, hd), h2 = make_head(&r, 65, n, hd);
        const Quantized z = quantize_head(h);
        const std::vector<float> with = run_prequantized(*all[s], true, h, z, h2, 0.17f);
        const std::vector<float> without = run_prequantized(*all[s], true, h, z, h2, 0.17f, false);
        ASSERT_EQ(0, std::memcmp(with.data(), without.data(), with.size() * sizeof(float)))
            << all[s]->name << " n " << n << " hd " << hd;
      }
}

}  // namespace
}  // namespace dtrt
