// Static memory planner: given buffers with a size and a lifetime [first, last] in
// execution steps, assign each an offset in one region so that no two buffers alive at
// the same step overlap. Greedy by size (TFLite Micro's GreedyMemoryPlanner): place the
// largest first, each at the lowest offset that clears every already placed buffer whose
// lifetime intersects its own. Works in scratch the caller provides; never allocates.
#pragma once
#include <cstddef>
#include <cstdint>

namespace dtrt {

struct PlanBuffer {
  size_t bytes;  // rounded up to 64 by the planner
  int first;     // first step that writes or reads it
  int last;      // last step that reads it (inclusive)
  size_t offset; // output: byte offset in the planned region
};

// Scratch the planner needs for n buffers (an order array and a gap list).
inline size_t planner_scratch_bytes(int n) { return static_cast<size_t>(n) * 2 * sizeof(int32_t); }

// Assigns offsets; returns the region size (bytes). `scratch` must hold
// planner_scratch_bytes(n) bytes, aligned for int32_t.
size_t plan_greedy(PlanBuffer* bufs, int n, void* scratch);

// The largest sum of sizes alive at any one step: no plan can be smaller.
size_t plan_lower_bound(const PlanBuffer* bufs, int n);

// True when no two buffers alive at the same step overlap in memory (the test oracle).
bool plan_is_valid(const PlanBuffer* bufs, int n, size_t region_bytes);

}  // namespace dtrt
