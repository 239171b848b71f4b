// The tiled deformable-attention kernels: ref::msda_hm_f32 (head-major values) equals
// ref::msda_f32 (mmcv's [keys][heads][hd] layout) after a transpose, and every fast set's
// msda_hm_f32 matches it within 1e-5·Σ|aw·v| (float sums in another order), with taps
// inside, on the border and far outside every level, NaN locations included.
#include <gtest/gtest.h>

#include <cmath>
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

}  // namespace
}  // namespace dtrt
