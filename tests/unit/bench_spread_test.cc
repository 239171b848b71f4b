// dt-bench's timing spread (tools/bench/spread.h): the order min ≤ median ≤ p90 ≤ p99 ≤ max
// for every count, and the nearest-rank percentiles on known values.
#include <gtest/gtest.h>

#include <vector>

#include "tools/bench/spread.h"

namespace dtrt {
namespace bench {
namespace {

TEST(BenchSpread, NoValuesIsAllZero) {
  const Spread s = spread_of({});
  EXPECT_EQ(s.min, 0);
  EXPECT_EQ(s.max, 0);
}

TEST(BenchSpread, OneValueIsEveryFigure) {
  const Spread s = spread_of({2.5});
  EXPECT_EQ(s.min, 2.5);
  EXPECT_EQ(s.median, 2.5);
  EXPECT_EQ(s.p90, 2.5);
  EXPECT_EQ(s.p99, 2.5);
  EXPECT_EQ(s.max, 2.5);
}

TEST(BenchSpread, NearestRankOnOneToHundred) {
  std::vector<double> v;
  for (int i = 100; i >= 1; --i) v.push_back(i);  // unsorted on purpose
  const Spread s = spread_of(v);
  EXPECT_EQ(s.min, 1);
  EXPECT_EQ(s.median, 51);  // the element at n/2 of the sorted values
  EXPECT_EQ(s.p90, 90);
  EXPECT_EQ(s.p99, 99);
  EXPECT_EQ(s.max, 100);
}

TEST(BenchSpread, OrderedForEveryCount) {
  for (int n = 1; n <= 40; ++n) {
    std::vector<double> v;
    for (int i = 0; i < n; ++i) v.push_back((i * 7919) % 13 + 0.5 * i);
    const Spread s = spread_of(v);
    EXPECT_LE(s.min, s.median) << n;
    EXPECT_LE(s.median, s.p90) << n;
    EXPECT_LE(s.p90, s.p99) << n;
    EXPECT_LE(s.p99, s.max) << n;
  }
}

}  // namespace
}  // namespace bench
}  // namespace dtrt
