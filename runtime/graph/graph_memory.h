// The memory side of a graph: named f32 buffers with lifetimes in node steps, planned
// into one region by the greedy planner. Shared by every graph of the runtime (the
// tokenizer, the decoder) so that planning, keeping and binding work the same way.
//
//   int b = mem.add("vit.block0", 4, shape);   // a planned buffer
//   mem.use(b, step);                           // once per node that reads or writes it
//   mem.plan(n_steps) → offsets;  mem.bind(planned_base) → pointers
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/core/planner.h"
#include "runtime/core/status.h"
#include "runtime/core/tensor.h"

namespace dtrt {

class GraphMemory {
 public:
  static constexpr int kMaxBuffers = 320;

  // Also forgets an earlier overflow: a graph re-planned after a refused config must plan.
  void clear() { n_ = 0, overflow_ = false; }
  // A planned f32 buffer; returns its id, or -1 when the table is full (plan() reports it).
  int add(const char* name, int ndim, const int64_t* shape);
  int add(const char* name, int64_t d0, int64_t d1 = 0, int64_t d2 = 0, int64_t d3 = 0);
  // A buffer that lives outside the plan (a weight, another graph's output).
  int add_external(const char* name, int ndim, const int64_t* shape);
  void use(int buffer, int step);
  void keep(int buffer) { if (buffer >= 0) buffers_[buffer].keep = true; }  // alive to the last step

  // Lifetimes → offsets. Unused buffers get a one-step lifetime.
  Status plan(int n_steps);
  size_t planned_bytes() const { return planned_; }
  size_t lower_bound() const { return lower_; }
  // Planned buffers point into `base`; external ones keep the pointer set_external gave.
  void bind(uint8_t* base);
  void set_external(int buffer, const void* ptr) { buffers_[buffer].ptr = static_cast<uint8_t*>(const_cast<void*>(ptr)); }

  float* f32(int buffer) const { return reinterpret_cast<float*>(buffers_[buffer].ptr); }
  TensorView view(int buffer) const;
  int64_t dim(int buffer, int d) const { return buffers_[buffer].shape[d]; }
  int count() const { return n_; }
  bool full() const { return n_ >= kMaxBuffers; }
  const char* name(int buffer) const { return buffers_[buffer].name; }
  const PlanBuffer& plan_of(int buffer) const { return plan_[buffer]; }

 private:
  struct Buffer {
    char name[40];
    int ndim;
    int64_t shape[4];  // f32 elements
    bool external;
    bool keep;
    uint8_t* ptr;
  };
  Buffer buffers_[kMaxBuffers];
  PlanBuffer plan_[kMaxBuffers];
  int32_t scratch_[2 * kMaxBuffers];
  int n_ = 0;
  bool overflow_ = false;
  size_t planned_ = 0, lower_ = 0;
};

}  // namespace dtrt
