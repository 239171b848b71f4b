// The spread of a benchmark's repeated timings: min, median, p90, p99, max. Header-only
// so the unit tests can check it without the tools.
//   median  the element at n/2 of the sorted values (the upper median for even n: what
//           dt-bench's `frame_s` and stage `s` always were)
//   pXX     nearest rank: the smallest value with at least XX % of the values at or below it
// so min ≤ median ≤ p90 ≤ p99 ≤ max for every n ≥ 1; all 0 for no values.
#pragma once
#include <algorithm>
#include <cmath>
#include <vector>

namespace dtrt {
namespace bench {

struct Spread {
  double min = 0, median = 0, p90 = 0, p99 = 0, max = 0;
};

inline double nearest_rank(const std::vector<double>& sorted, double percent) {
  const size_t n = sorted.size();
  size_t rank = static_cast<size_t>(std::ceil(percent / 100.0 * static_cast<double>(n)));
  rank = std::min(std::max<size_t>(rank, 1), n);
  return sorted[rank - 1];
}

inline Spread spread_of(std::vector<double> v) {
  Spread s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.min = v.front(), s.max = v.back(), s.median = v[v.size() / 2];
  s.p90 = std::max(s.median, nearest_rank(v, 90));
  s.p99 = std::max(s.p90, nearest_rank(v, 99));
  return s;
}

}  // namespace bench
}  // namespace dtrt
