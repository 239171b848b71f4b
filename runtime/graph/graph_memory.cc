#include "runtime/graph/graph_memory.h"

#include <cstdio>
#include <cstring>

namespace dtrt {

int GraphMemory::add(const char* name, int ndim, const int64_t* shape) {
  if (n_ >= kMaxBuffers || ndim < 1 || ndim > 4) {
    overflow_ = true;
    return -1;
  }
  Buffer& b = buffers_[n_];
  std::memset(&b, 0, sizeof b);
  std::snprintf(b.name, sizeof b.name, "%s", name);
  b.ndim = ndim;
  int64_t n = 1;
  for (int i = 0; i < ndim; ++i) b.shape[i] = shape[i], n *= shape[i];
  plan_[n_] = PlanBuffer{static_cast<size_t>(n) * sizeof(float), 1 << 30, -1, 0};
  return n_++;
}

int GraphMemory::add(const char* name, int64_t d0, int64_t d1, int64_t d2, int64_t d3) {
  const int64_t s[4] = {d0, d1, d2, d3};
  return add(name, d1 == 0 ? 1 : d2 == 0 ? 2 : d3 == 0 ? 3 : 4, s);
}

int GraphMemory::add_external(const char* name, int ndim, const int64_t* shape) {
  const int b = add(name, ndim, shape);
  if (b >= 0) {
    buffers_[b].external = true;
    plan_[b].bytes = 0;
  }
  return b;
}

void GraphMemory::use(int buffer, int step) {
  if (buffer < 0 || buffer >= n_) return;
  if (step < plan_[buffer].first) plan_[buffer].first = step;
  if (step > plan_[buffer].last) plan_[buffer].last = step;
}

Status GraphMemory::plan(int n_steps) {
  if (overflow_) return make_status(StatusCode::kUnsupported, "graph needs more than %d buffers", kMaxBuffers);
  for (int b = 0; b < n_; ++b) {
    if (plan_[b].last < 0) plan_[b].first = plan_[b].last = 0;
    if (buffers_[b].keep) plan_[b].last = n_steps - 1;
  }
  planned_ = plan_greedy(plan_, n_, scratch_);
  lower_ = plan_lower_bound(plan_, n_);
  if (!plan_is_valid(plan_, n_, planned_))
    return make_status(StatusCode::kInternal, "memory plan has overlapping live buffers");
  return Status::Ok();
}

void GraphMemory::bind(uint8_t* base) {
  for (int b = 0; b < n_; ++b)
    if (!buffers_[b].external) buffers_[b].ptr = base + plan_[b].offset;
}

TensorView GraphMemory::view(int buffer) const {
  const Buffer& b = buffers_[buffer];
  return make_view(DType::kF32, b.ptr, b.ndim, b.shape);
}

}  // namespace dtrt
