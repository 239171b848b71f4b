// The static memory planner (runtime/core/planner.h), checked against an oracle written
// here: a step-by-step walk over the live set, independent of plan_is_valid.
#include "runtime/core/planner.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "runtime/core/arena.h"
#include "runtime/core/config.h"
#include "runtime/graph/tokenizer.h"

namespace dtrt {
namespace {

size_t round64(size_t n) { return (n + 63) / 64 * 64; }

// Brute force: for every step, every pair of buffers alive at that step must occupy
// disjoint byte ranges [offset, offset + bytes); every buffer must end inside `region`.
// Zero-byte buffers occupy nothing. Returns an empty string when the plan is valid,
// else a description of the first violation.
std::string oracle_violation(const std::vector<PlanBuffer>& b, size_t region) {
  int lo = 0, hi = -1;
  for (size_t i = 0; i < b.size(); ++i) {
    if (b[i].offset + b[i].bytes > region)
      return "buffer " + std::to_string(i) + " ends at " + std::to_string(b[i].offset + b[i].bytes) +
             " > region " + std::to_string(region);
    if (i == 0 || b[i].first < lo) lo = b[i].first;
    if (i == 0 || b[i].last > hi) hi = b[i].last;
  }
  std::vector<int> alive;
  for (int t = lo; t <= hi; ++t) {
    alive.clear();
    for (size_t i = 0; i < b.size(); ++i)
      if (b[i].first <= t && t <= b[i].last && b[i].bytes > 0) alive.push_back(static_cast<int>(i));
    for (size_t x = 0; x < alive.size(); ++x)
      for (size_t y = x + 1; y < alive.size(); ++y) {
        const PlanBuffer& p = b[alive[x]];
        const PlanBuffer& q = b[alive[y]];
        const bool overlap = p.offset < q.offset + q.bytes && q.offset < p.offset + p.bytes;
        if (overlap)
          return "buffers " + std::to_string(alive[x]) + " [" + std::to_string(p.offset) + ", +" +
                 std::to_string(p.bytes) + ") and " + std::to_string(alive[y]) + " [" + std::to_string(q.offset) +
                 ", +" + std::to_string(q.bytes) + ") both alive at step " + std::to_string(t);
      }
  }
  return "";
}

// The largest sum of 64-rounded sizes alive at one step, by walking every step.
size_t oracle_lower_bound(const std::vector<PlanBuffer>& b, const std::vector<size_t>& sizes) {
  if (b.empty()) return 0;
  int lo = b[0].first, hi = b[0].last;
  for (const PlanBuffer& x : b) lo = std::min(lo, x.first), hi = std::max(hi, x.last);
  size_t best = 0;
  for (int t = lo; t <= hi; ++t) {
    size_t live = 0;
    for (size_t i = 0; i < b.size(); ++i)
      if (b[i].first <= t && t <= b[i].last) live += round64(sizes[i]);
    best = std::max(best, live);
  }
  return best;
}

size_t run_plan(std::vector<PlanBuffer>* bufs) {
  std::vector<int32_t> scratch(2 * bufs->size() + 1);
  return plan_greedy(bufs->data(), static_cast<int>(bufs->size()), scratch.data());
}

std::vector<PlanBuffer> random_buffers(std::mt19937_64& rng, int n) {
  std::uniform_int_distribution<int> steps_d(1, 300);
  const int steps = steps_d(rng);
  std::vector<PlanBuffer> b(static_cast<size_t>(n));
  for (PlanBuffer& x : b) {
    const int kind = static_cast<int>(rng() % 8);
    if (kind == 0) x.bytes = 0;                                 // empty
    else if (kind == 1) x.bytes = 64 * (1 + rng() % 64);        // already aligned
    else if (kind == 2) x.bytes = 1 + rng() % 200;              // tiny
    else x.bytes = rng() % (1024 * 1024 + 1);                   // 0..1 MB
    x.first = static_cast<int>(rng() % static_cast<uint64_t>(steps));
    // Mostly short lifetimes, some long ones.
    const int max_len = (rng() % 4 == 0) ? steps : std::max(1, steps / 10);
    x.last = std::min(steps - 1, x.first + static_cast<int>(rng() % static_cast<uint64_t>(max_len)));
    x.offset = 0xdeadbeef;  // must be overwritten
  }
  return b;
}

TEST(Planner, RandomBufferSetsAgainstOracle) {
  std::mt19937_64 rng(20240611);
  int trials_with_overlap = 0;
  double worst_ratio = 0.0;
  for (int trial = 0; trial < 500; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 200);
    std::vector<PlanBuffer> b = random_buffers(rng, n);
    std::vector<size_t> sizes(b.size());
    for (size_t i = 0; i < b.size(); ++i) sizes[i] = b[i].bytes;

    const size_t total = run_plan(&b);
    SCOPED_TRACE("trial " + std::to_string(trial) + ", n " + std::to_string(n));
    for (size_t i = 0; i < b.size(); ++i) {
      ASSERT_EQ(b[i].bytes, round64(sizes[i])) << "buffer " << i << " not rounded up to 64";
      ASSERT_EQ(b[i].offset % 64, 0u) << "buffer " << i << " offset " << b[i].offset;
      ASSERT_LE(b[i].offset + b[i].bytes, total) << "buffer " << i;
    }
    const std::string why = oracle_violation(b, total);
    ASSERT_EQ(why, "");
    ASSERT_TRUE(plan_is_valid(b.data(), n, total)) << "plan_is_valid rejects a plan the oracle accepts";

    const size_t lb = oracle_lower_bound(b, sizes);
    ASSERT_EQ(plan_lower_bound(b.data(), n), lb);
    ASSERT_GE(total, lb);
    size_t sum = 0, biggest = 0;
    for (size_t s : sizes) sum += round64(s), biggest = std::max(biggest, round64(s));
    ASSERT_LE(total, sum) << "greedy plan larger than no reuse at all";
    ASSERT_GE(total, biggest);
    if (lb > 0) worst_ratio = std::max(worst_ratio, static_cast<double>(total) / static_cast<double>(lb));
    if (total < sum) ++trials_with_overlap;
  }
  // The generator must have produced plans where reuse happens, or the test proves little.
  EXPECT_GT(trials_with_overlap, 250);
  std::printf("[planner] 500 random sets: worst planned/lower_bound %.3f\n", worst_ratio);
}

// plan_is_valid must agree with the oracle on arbitrary (not greedy) offset assignments,
// about half of which are invalid.
TEST(Planner, PlanIsValidAgreesWithOracleOnRandomOffsets) {
  std::mt19937_64 rng(77);
  int valid = 0, invalid = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 12);
    std::vector<PlanBuffer> b(static_cast<size_t>(n));
    for (PlanBuffer& x : b) {
      x.bytes = 64 * (rng() % 4);
      x.first = static_cast<int>(rng() % 10);
      x.last = x.first + static_cast<int>(rng() % 4);
      x.offset = 64 * (rng() % 8);
    }
    const size_t region = 64 * (4 + rng() % 8);
    const bool mine = oracle_violation(b, region).empty();
    ASSERT_EQ(plan_is_valid(b.data(), n, region), mine) << "trial " << trial;
    (mine ? valid : invalid)++;
  }
  EXPECT_GT(valid, 200);
  EXPECT_GT(invalid, 200);
}

TEST(Planner, CorruptedPlanIsDetected) {
  std::mt19937_64 rng(5);
  int corrupted = 0;
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<PlanBuffer> b = random_buffers(rng, 100);
    const size_t total = run_plan(&b);
    ASSERT_TRUE(oracle_violation(b, total).empty());
    // Find two non-empty buffers with intersecting lifetimes at different offsets and
    // move one onto the other.
    bool done = false;
    for (size_t i = 0; i < b.size() && !done; ++i)
      for (size_t j = i + 1; j < b.size() && !done; ++j) {
        if (b[i].bytes == 0 || b[j].bytes == 0) continue;
        if (!(b[i].first <= b[j].last && b[j].first <= b[i].last)) continue;
        std::vector<PlanBuffer> bad = b;
        bad[j].offset = bad[i].offset;
        const size_t region = std::max(total, bad[j].offset + bad[j].bytes);
        EXPECT_FALSE(oracle_violation(bad, region).empty());
        EXPECT_FALSE(plan_is_valid(bad.data(), static_cast<int>(bad.size()), region));
        // A one-byte shift into the neighbour is also an overlap.
        bad = b;
        if (b[j].offset > b[i].offset) bad[j].offset = b[i].offset + b[i].bytes - 1;
        else bad[i].offset = b[j].offset + b[j].bytes - 1;
        const size_t region2 = total + 64;
        EXPECT_FALSE(oracle_violation(bad, region2).empty());
        EXPECT_FALSE(plan_is_valid(bad.data(), static_cast<int>(bad.size()), region2));
        done = true;
        ++corrupted;
      }
    // A region one byte too small is invalid too.
    EXPECT_FALSE(plan_is_valid(b.data(), static_cast<int>(b.size()), total - 1));
  }
  EXPECT_GT(corrupted, 40);
}

TEST(Planner, EmptySet) {
  int32_t scratch[2];
  EXPECT_EQ(plan_greedy(nullptr, 0, scratch), 0u);
  EXPECT_EQ(plan_lower_bound(nullptr, 0), 0u);
  EXPECT_TRUE(plan_is_valid(nullptr, 0, 0));
}

TEST(Planner, AllZeroSize) {
  std::vector<PlanBuffer> b(17);
  for (size_t i = 0; i < b.size(); ++i) b[i] = PlanBuffer{0, static_cast<int>(i % 3), static_cast<int>(i % 3) + 2, 999};
  EXPECT_EQ(run_plan(&b), 0u);
  EXPECT_EQ(plan_lower_bound(b.data(), static_cast<int>(b.size())), 0u);
  for (const PlanBuffer& x : b) EXPECT_EQ(x.offset % 64, 0u);
  EXPECT_TRUE(plan_is_valid(b.data(), static_cast<int>(b.size()), 0));
}

TEST(Planner, OneBuffer) {
  std::vector<PlanBuffer> b = {PlanBuffer{1000, 3, 7, 12345}};
  EXPECT_EQ(run_plan(&b), 1024u);
  EXPECT_EQ(b[0].offset, 0u);
  EXPECT_EQ(b[0].bytes, 1024u);
  EXPECT_EQ(plan_lower_bound(b.data(), 1), 1024u);
}

TEST(Planner, IdenticalLifetimesStack) {
  // Everyone alive at once: no reuse possible, total == sum of rounded sizes.
  const size_t sizes[] = {100, 64, 1, 4096, 777, 0, 65, 300000};
  std::vector<PlanBuffer> b;
  size_t sum = 0;
  for (size_t s : sizes) b.push_back(PlanBuffer{s, 2, 5, 0}), sum += round64(s);
  const size_t total = run_plan(&b);
  EXPECT_EQ(total, sum);
  EXPECT_EQ(plan_lower_bound(b.data(), static_cast<int>(b.size())), sum);
  EXPECT_TRUE(oracle_violation(b, total).empty());
}

TEST(Planner, DisjointLifetimesShare) {
  // One buffer per step: all can live at offset 0, total == the largest.
  const size_t sizes[] = {100, 64, 1, 4096, 777, 0, 65, 300000, 5};
  std::vector<PlanBuffer> b;
  size_t biggest = 0;
  for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; ++i) {
    b.push_back(PlanBuffer{sizes[i], static_cast<int>(i), static_cast<int>(i), 1});
    biggest = std::max(biggest, round64(sizes[i]));
  }
  const size_t total = run_plan(&b);
  EXPECT_EQ(total, biggest);
  EXPECT_EQ(plan_lower_bound(b.data(), static_cast<int>(b.size())), biggest);
  for (const PlanBuffer& x : b) EXPECT_EQ(x.offset, 0u);
}

TEST(Planner, ChainReusesFreedSpace) {
  // a[0,1] b[1,2] c[2,3] d[3,4] of equal size: two slots suffice.
  std::vector<PlanBuffer> b;
  for (int i = 0; i < 4; ++i) b.push_back(PlanBuffer{4096, i, i + 1, 0});
  EXPECT_EQ(run_plan(&b), 2u * 4096);
  EXPECT_NE(b[0].offset, b[1].offset);
  EXPECT_NE(b[1].offset, b[2].offset);
  EXPECT_TRUE(oracle_violation(b, 2 * 4096).empty());
}

// The plans the tokenizer builds for every preset.
class PlannerPresets : public ::testing::TestWithParam<std::tuple<const char*, bool>> {};

TEST_P(PlannerPresets, TokenizerPlanHasNoLiveOverlap) {
  const char* preset = std::get<0>(GetParam());
  TokenizerOptions opts;
  opts.keep_stages = std::get<1>(GetParam());
  ModelConfig cfg;
  ASSERT_TRUE(preset_config(preset, &cfg));
  auto tok = std::make_unique<Tokenizer>();
  Status st = tok->plan(cfg, opts);
  ASSERT_TRUE(st.ok()) << st.message;
  const PlanSummary& s = tok->summary();
  const int n = tok->buffer_count();
  ASSERT_GT(n, 10);
  ASSERT_EQ(n, s.n_buffers);
  std::vector<PlanBuffer> b(static_cast<size_t>(n));
  std::vector<size_t> sizes(b.size());
  size_t nonzero = 0;
  for (int i = 0; i < n; ++i) {
    b[static_cast<size_t>(i)] = tok->buffer_plan(i);
    sizes[static_cast<size_t>(i)] = b[static_cast<size_t>(i)].bytes;
    EXPECT_EQ(b[static_cast<size_t>(i)].offset % 64, 0u) << tok->buffer_name(i);
    EXPECT_GE(b[static_cast<size_t>(i)].first, 0) << tok->buffer_name(i);
    EXPECT_LE(b[static_cast<size_t>(i)].first, b[static_cast<size_t>(i)].last) << tok->buffer_name(i);
    EXPECT_LT(b[static_cast<size_t>(i)].last, s.n_nodes) << tok->buffer_name(i);
    if (sizes[static_cast<size_t>(i)] > 0) ++nonzero;
  }
  EXPECT_GT(nonzero, 10u);
  EXPECT_EQ(oracle_violation(b, s.planned_bytes), "");
  const size_t lb = oracle_lower_bound(b, sizes);
  EXPECT_EQ(s.lower_bound, lb);
  EXPECT_GE(s.planned_bytes, lb);
  const double ratio = static_cast<double>(s.planned_bytes) / static_cast<double>(lb);
  std::printf("[planner] %-5s keep_stages=%d: %d buffers, planned %zu B, lower bound %zu B, ratio %.3f\n", preset,
              opts.keep_stages ? 1 : 0, n, s.planned_bytes, lb, ratio);
  EXPECT_LE(ratio, 1.25);
  EXPECT_EQ(s.arena_bytes, Arena::bytes_needed(s.planned_bytes, s.persistent_bytes));
  EXPECT_EQ(tok->required_arena_bytes(), s.arena_bytes);
  size_t free_standing = 0;
  EXPECT_TRUE(required_arena_bytes(cfg, opts, &free_standing).ok());
  EXPECT_EQ(free_standing, s.arena_bytes);
}

INSTANTIATE_TEST_SUITE_P(Planner, PlannerPresets,
                         ::testing::Combine(::testing::Values("tiny", "ecu", "paper"), ::testing::Bool()),
                         [](const ::testing::TestParamInfo<PlannerPresets::ParamType>& i) {
                           return std::string(std::get<0>(i.param)) + (std::get<1>(i.param) ? "_keep" : "_nokeep");
                         });

TEST(Planner, KeepStagesNeverShrinksThePlan) {
  for (const char* preset : {"tiny", "ecu", "paper"}) {
    ModelConfig cfg;
    ASSERT_TRUE(preset_config(preset, &cfg));
    TokenizerOptions off, on;
    on.keep_stages = true;
    size_t a = 0, b = 0;
    ASSERT_TRUE(required_arena_bytes(cfg, off, &a).ok());
    ASSERT_TRUE(required_arena_bytes(cfg, on, &b).ok());
    EXPECT_GT(b, a) << preset << ": keeping stage outputs alive must cost arena";
  }
}

}  // namespace
}  // namespace dtrt
