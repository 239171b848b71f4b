// One Linear (or conv as im2col rows) in the precision its weight is stored in, on a
// kernel set: the call every graph node makes (the tokenizer, the decoder, the heads).
//   y[M, out] = act(x[M, in] · Wᵀ + b), rows ldx / ldy floats apart
// f32: ks.linear_f32; bf16: ks.linear_bf16 (x rounded to bf16); int8: ks.linear_s8 with the
// weight's per-tensor input scale and its per-channel tables (deq, wsum) filled at init.
// pack: 64-byte aligned scratch of kern::linear_pack_bytes(l.in). packed (int8 only, may be
// null): l's weights packed ahead by an S8Prepack, read instead of the file's.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/graph/weights.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {

void run_linear(const kern::KernelSet& ks, const LinearW& l, const float* x, int64_t M, int64_t ldx, float* y,
                int64_t ldy, kern::Act act, void* pack, const int8_t* packed = nullptr);

// The int8 weights a node runs on many row chunks, packed once per frame into the node's
// scratch in the kernel set's layout (KernelSet::pack_weights_s8), so that the chunks'
// linear_s8 calls do not each repack them. The packing runs as tasks of column ranges,
// which the node spreads over its workers (beside other work that does not read them).
// Sets that read the file's layout, and Linears that are not int8, pack nothing.
class S8Prepack {
 public:
  // Scratch bytes for weights of K inputs and N outputs (64-byte aligned parts included).
  static size_t bytes(int64_t K, int64_t N) { return kern::packed_weights_s8_bytes(K, N) + 64; }

  explicit S8Prepack(const kern::KernelSet& ks) : ks_(ks) {}
  // Queues l's weights into `dst` (`capacity` bytes of scratch); returns what run_linear
  // reads as `packed` once the tasks ran: the aligned start in dst, or null (nothing queued:
  // not int8, a set without a layout of its own, or less than bytes(l.in, l.out) of room).
  const int8_t* add(const LinearW& l, void* dst, size_t capacity);
  int tasks() const { return n_; }
  void run(int task) const;

 private:
  static constexpr int kMaxJobs = 64;
  static constexpr int64_t kColumnsPerJob = 4 * kern::kS8PackColumns;
  struct Job {
    const LinearW* l;
    int8_t* dst;
    int64_t n0, n1;
  };
  const kern::KernelSet& ks_;
  Job jobs_[kMaxJobs];
  int n_ = 0;
};

// The int8 tables of a Linear (deq[n] = in_scale·w_scale[n], wsum[n] = Σ_k q[n, k]) into
// deq / wsum, which must hold l.out entries; other precisions need none.
void fill_s8_tables(LinearW* l, float* deq, int32_t* wsum);

}  // namespace dtrt
