#include "runtime/graph/linear.h"

#include "runtime/kernels/ref/gemm.h"

namespace dtrt {

void run_linear(const kern::KernelSet& ks, const LinearW& l, const float* x, int64_t M, int64_t ldx, float* y,
                int64_t ldy, kern::Act act, void* pack, const int8_t* packed) {
  if (M <= 0) return;
  switch (l.dtype) {
    case DType::kBF16:
      return ks.linear_bf16(x, M, l.in, ldx, static_cast<const uint16_t*>(l.data), l.b, l.out, y, ldy, act, pack);
    case DType::kI8:
      if (packed)
        return ks.linear_s8_packed(x, M, l.in, ldx, l.in_scale, packed, l.deq, l.wsum, l.b, l.out, y, ldy, act,
                                   nullptr, 0.0f, pack);
      return ks.linear_s8(x, M, l.in, ldx, l.in_scale, static_cast<const int8_t*>(l.data), l.deq, l.wsum, l.b, l.out, y,
                          ldy, act, nullptr, 0.0f, pack);
    default:
      return ks.linear_f32(x, M, l.in, ldx, l.w, l.in, l.b, l.out, y, ldy, act, pack);
  }
}

// Column ranges of kColumnsPerJob (a multiple of the set's pack granule); a weight too
// large for the job table is not queued, and runs on the file's layout (still correct).
const int8_t* S8Prepack::add(const LinearW& l, void* dst, size_t capacity) {
  if (!ks_.packs_s8_weights || l.dtype != DType::kI8 || l.out <= 0 || capacity < bytes(l.in, l.out)) return nullptr;
  const int64_t jobs = (l.out + kColumnsPerJob - 1) / kColumnsPerJob;
  if (n_ + jobs > kMaxJobs) return nullptr;
  int8_t* at = reinterpret_cast<int8_t*>((reinterpret_cast<uintptr_t>(dst) + 63) / 64 * 64);
  for (int64_t j = 0; j < jobs; ++j) {
    const int64_t n0 = j * kColumnsPerJob, n1 = n0 + kColumnsPerJob < l.out ? n0 + kColumnsPerJob : l.out;
    jobs_[n_++] = Job{&l, at, n0, n1};
  }
  return at;
}

void S8Prepack::run(int task) const {
  const Job& j = jobs_[task];
  ks_.pack_weights_s8(static_cast<const int8_t*>(j.l->data), j.l->in, j.l->out, j.n0, j.n1, j.dst);
}

void fill_s8_tables(LinearW* l, float* deq, int32_t* wsum) {
  l->deq = deq;
  l->wsum = wsum;
  for (int64_t n = 0; n < l->out; ++n) deq[n] = l->in_scale * l->w_scale[n];
  ref::weight_row_sums_s8(static_cast<const int8_t*>(l->data), l->out, l->in, wsum);
}

}  // namespace dtrt
