// libFuzzer target: dt-op's input validation and kernels (host/kernel_op.h). The first
// byte picks the OP, the rest is a safetensors file of its tensors; small limits keep
// each run fast (an accepted input runs the kernel, so a validation gap is a crash here).
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "host/kernel_op.h"
#include "host/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const char* const kOps[] = {"msda", "layernorm", "gemm", "masked_attention"};
  dtrt::SafetensorsFile in;
  if (!in.parse(std::vector<uint8_t>(data + 1, data + size)).ok()) return 0;
  dtrt::KernelOpLimits limits;
  limits.max_elements = int64_t{1} << 16;
  limits.max_work = int64_t{1} << 22;
  dtrt::SafetensorsWriter out;
  (void)dtrt::run_kernel_op(kOps[data[0] % 4], in, limits, &out);
  return 0;
}
