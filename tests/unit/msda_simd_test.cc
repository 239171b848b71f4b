// The tiled deformable-attention kernels: ref::msda_hm_f32 (head-major values) equals
// ref::msda_f32 (mmcv's [keys][heads][hd] layout) after a transpose, and every fast set's
// msda_hm_f32 matches it within 1e-5·Σ|aw·v| (float sums in another order), with taps
// inside, on the border and far outside every level, NaN locations included.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "host/seeded_init.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {
namespace {

TEST(MsdaSimd, HeadMajorMatchesReferenceAndFastSets) {
  SplitMix64 r{9};
  const int32_t hw[8] = {7, 13, 4, 6, 2, 3, 1, 1};
  const int64_t start[4] = {0, 91, 115, 121}, keys = 122;
  const ref::MsdaLevels lv{4, hw, start};
  const kern::KernelSet* sets[kern::kMaxKernelSets];
  const int nsets = kern::available_kernels(sets, kern::kMaxKernelSets);
  int nfast = 0;
  for (int64_t hd : {1, 8, 16, 32, 40, 64}) {
    const int64_t H = 3, P = 5, nq = 9, C = H * hd;
    std::vector<float> v(keys * C), vhm(keys * C), loc(nq * H * 4 * P * 2), aw(nq * H * 4 * P);
    for (float& x : v) x = r.uniform(-1, 1);
    for (int64_t k = 0; k < keys; ++k)
      for (int64_t h = 0; h < H; ++h)
        for (int64_t d = 0; d < hd; ++d) vhm[(h * keys + k) * hd + d] = v[k * C + h * hd + d];
    for (size_t i = 0; i < loc.size(); ++i) {
      const uint64_t kind = r.next() % 8;
      loc[i] = kind == 0 ? r.uniform(-3, 4) : kind == 1 ? (r.next() % 2 ? 0.0f : 1.0f) : r.uniform(-0.1f, 1.1f);
    }
    loc[3] = NAN;
    loc[10] = 1e30f;
    for (float& x : aw) x = r.uniform(0, 1);
    std::vector<float> a(nq * C), b(nq * C, 1.0f);
    ref::msda_f32(v.data(), lv, H, hd, loc.data(), aw.data(), nq, P, a.data(), false);
    ref::msda_hm_f32(vhm.data(), keys, lv, H, hd, loc.data(), aw.data(), nq, P, b.data(), false);
    for (size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a[i], b[i]) << "hd " << hd;  // same sums, same order
    double mag = 0;
    for (float x : aw) mag += x;
    for (int s = 0; s < nsets; ++s) {
      if (sets[s] == kern::scalar_kernels()) continue;  // the reference itself
      nfast += hd == 1;
      std::vector<float> c(nq * C, 0.5f), d0(nq * C, 0.5f);
      sets[s]->msda_hm_f32(vhm.data(), keys, lv, H, hd, loc.data(), aw.data(), nq, P, c.data(), true);
      ref::msda_hm_f32(vhm.data(), keys, lv, H, hd, loc.data(), aw.data(), nq, P, d0.data(), true);
      for (size_t i = 0; i < c.size(); ++i) ASSERT_NEAR(c[i], d0[i], 1e-5 * mag) << sets[s]->name << " hd " << hd;
    }
  }
  if (nfast == 0) GTEST_SKIP() << "head-major reference checked; no fast kernel set on this CPU to compare";
}

// kern::ca_locations on every set the CPU runs equals ref::ca_locations bit for bit: point
// counts whose 2P floats fill a vector, leave a tail or less than one (P = 3, 12, 8, 5),
// the largest the config allows (P = 64, Z = 16), and offsets with NaN, ±Inf, huge values
// and −0 (the sum of a −0 product and a +0 anchor is +0 in both).
TEST(MsdaSimd, CrossAttentionLocationsEqualTheReference) {
  SplitMix64 r{10};
  const kern::KernelSet* sets[kern::kMaxKernelSets];
  const int nsets = kern::available_kernels(sets, kern::kMaxKernelSets);
  struct Shape {
    int64_t H, L, P, Z;
  };
  int cases = 0;
  for (const Shape& sh : {Shape{8, 4, 8, 4}, Shape{3, 2, 3, 3}, Shape{2, 4, 12, 4}, Shape{1, 1, 5, 1},
                          Shape{2, 3, 64, 16}, Shape{5, 4, 6, 2}}) {
    const int64_t n = sh.H * sh.L * sh.P * 2;
    std::vector<float> ref_pts(sh.Z * 2), off(n + 3), inv_wh(sh.L * 2);
    for (float& x : ref_pts) x = r.uniform(-0.5f, 1.5f);
    for (float& x : inv_wh) x = 1.0f / static_cast<float>(1 + r.next() % 97);
    for (float& x : off) x = r.uniform(-40.0f, 40.0f);
    off[1] = NAN, off[2] = INFINITY, off[n - 1] = -INFINITY, off[n / 2] = 3e38f, off[3] = -0.0f;
    ref_pts[1] = 0.0f;
    std::vector<float> want(n + 5, 7.0f);
    ref::ca_locations(ref_pts.data(), sh.Z, off.data() + 1, sh.H, sh.L, sh.P, inv_wh.data(), want.data() + 1);
    for (int s = 0; s < nsets; ++s) {
      std::vector<float> got(n + 5, 7.0f);  // written one float in, fenced on both sides
      kern::ca_locations(*sets[s], ref_pts.data(), sh.Z, off.data() + 1, sh.H, sh.L, sh.P, inv_wh.data(),
                         got.data() + 1);
      for (int64_t i = 0; i < n + 5; ++i) {
        uint32_t a, b;
        std::memcpy(&a, &want[i], 4);
        std::memcpy(&b, &got[i], 4);
        ASSERT_EQ(a, b) << sets[s]->name << " H" << sh.H << " L" << sh.L << " P" << sh.P << " Z" << sh.Z << " at " << i;
      }
      ++cases;
    }
  }
  std::printf("[ ca_locations ] %d set × shape cases bit-exact\n", cases);
}

}  // namespace
}  // namespace dtrt
