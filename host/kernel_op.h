// One runtime kernel on named tensors, every input validated first: what dt-op runs
// (tools/dt_op_main.cc, the OPs' tensors are listed there) and what its fuzz target
// (tests/fuzz/kernel_op_fuzz.cc) drives with arbitrary safetensors files.
//
// Validation, before any buffer is sized: every required tensor present with its dtype
// and rank; every dimension >= 1 but gemm's K (K = 0 is an empty sum: out = bias; an empty
// eps used to be read); the dimensions consistent with each other; every
// size product overflow-checked and within the limits; the values the kernel turns into
// integers (sampling locations, tile sizes, mask bytes) in range. Host code.
#pragma once
#include <cstdint>
#include <string>

#include "host/safetensors.h"
#include "runtime/core/status.h"

namespace dtrt {

struct KernelOpLimits {
  int64_t max_elements = int64_t{1} << 28;  // of any output or scratch buffer (1 GiB of f32)
  int64_t max_work = int64_t{1} << 42;      // multiply-adds of one call
};

// kInvalidArgument (naming the tensor and the rule) or kUnsupported (an unknown OP); on
// success the OP's outputs are added to *out.
Status run_kernel_op(const std::string& op, const SafetensorsFile& in, const KernelOpLimits& limits,
                     SafetensorsWriter* out);

}  // namespace dtrt
