#include "runtime/core/planner.h"

#include "runtime/core/arena.h"

namespace dtrt {

namespace {

bool lifetimes_overlap(const PlanBuffer& a, const PlanBuffer& b) {
  return a.first <= b.last && b.first <= a.last;
}

// Insertion sort (n is at most a few hundred; no std::sort to keep the library lean
// and the order deterministic): larger first, then earlier first, then index.
void sort_by_size(const PlanBuffer* bufs, int32_t* order, int n) {
  for (int i = 0; i < n; ++i) order[i] = i;
  for (int i = 1; i < n; ++i) {
    const int32_t cur = order[i];
    int j = i - 1;
    auto before = [&](int32_t a, int32_t b) {
      if (bufs[a].bytes != bufs[b].bytes) return bufs[a].bytes > bufs[b].bytes;
      if (bufs[a].first != bufs[b].first) return bufs[a].first < bufs[b].first;
      return a < b;
    };
    while (j >= 0 && before(cur, order[j])) {
      order[j + 1] = order[j];
      --j;
    }
    order[j + 1] = cur;
  }
}

}  // namespace

size_t plan_greedy(PlanBuffer* bufs, int n, void* scratch) {
  int32_t* order = static_cast<int32_t*>(scratch);
  int32_t* placed = order + n;  // buffers already placed, kept sorted by offset
  for (int i = 0; i < n; ++i) bufs[i].bytes = align_up(bufs[i].bytes);
  sort_by_size(bufs, order, n);

  int n_placed = 0;
  size_t total = 0;
  for (int k = 0; k < n; ++k) {
    PlanBuffer& b = bufs[order[k]];
    // Walk the placed buffers in offset order; take the first gap that fits among
    // those whose lifetime intersects b's.
    size_t candidate = 0;
    for (int p = 0; p < n_placed; ++p) {
      const PlanBuffer& o = bufs[placed[p]];
      if (!lifetimes_overlap(o, b) || b.bytes == 0 || o.bytes == 0) continue;
      if (o.offset >= candidate + b.bytes) break;  // gap before o is big enough
      if (o.offset + o.bytes > candidate) candidate = o.offset + o.bytes;
    }
    b.offset = candidate;
    // Insert into the offset-sorted list.
    int pos = n_placed;
    while (pos > 0 && bufs[placed[pos - 1]].offset > b.offset) {
      placed[pos] = placed[pos - 1];
      --pos;
    }
    placed[pos] = order[k];
    ++n_placed;
    if (b.offset + b.bytes > total) total = b.offset + b.bytes;
  }
  return total;
}

size_t plan_lower_bound(const PlanBuffer* bufs, int n) {
  size_t best = 0;
  // The live set only grows at a buffer's first step, so those are the steps to check.
  for (int i = 0; i < n; ++i) {
    const int t = bufs[i].first;
    size_t live = 0;
    for (int j = 0; j < n; ++j)
      if (bufs[j].first <= t && t <= bufs[j].last) live += align_up(bufs[j].bytes);
    if (live > best) best = live;
  }
  return best;
}

bool plan_is_valid(const PlanBuffer* bufs, int n, size_t region_bytes) {
  for (int i = 0; i < n; ++i) {
    if (bufs[i].offset + bufs[i].bytes > region_bytes) return false;
    for (int j = i + 1; j < n; ++j) {
      if (!lifetimes_overlap(bufs[i], bufs[j]) || bufs[i].bytes == 0 || bufs[j].bytes == 0) continue;
      const bool disjoint = bufs[i].offset + bufs[i].bytes <= bufs[j].offset ||
                            bufs[j].offset + bufs[j].bytes <= bufs[i].offset;
      if (!disjoint) return false;
    }
  }
  return true;
}

}  // namespace dtrt
