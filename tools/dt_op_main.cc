// dt-op: runs one runtime kernel on tensors from a safetensors file, so users can
// validate kernels against their own references. A stable interface:
//   dt-op OP --inputs in.safetensors -o out.safetensors [--precision fp32]
// OPs and their tensors (all f32 unless noted):
//   msda       value [bs, n_keys, heads, hd], spatial_shapes i64 [L, 2] (H, W),
//              sampling_locations [bs, nq, heads, L, P, 2], attention_weights [bs, nq, heads, L, P]
//              → out [bs, nq, heads·hd]   (mmcv multi_scale_deformable_attn_pytorch)
//   layernorm  x [..., C], weight [C], bias [C], optional eps [1] (default 1e-5) → out (shape of x)
//   gemm       a [M, K], b [K, N], optional bias [N] → out [M, N] = a·b + bias
//   masked_attention  q [heads, Nq, hd], k [heads, Nk, hd], v [heads, Nk, hd], mask u8 [Nq, Nk]
//              (1 = may attend, 0 = masked), optional tile i64 [2] (query, key tile; default 64, 64)
//              → out [heads, Nq, hd] = softmax(q·kᵀ/√hd) v with masked weights exactly 0 and
//              zeros for a row that allows nothing (the tiled kernel, runtime/kernels/ref/
//              masked_attention.h), and tiles i64 [3]: tile pairs summarised none / all / mixed
// Every input is validated before a buffer is sized (host/kernel_op.h): dimensions >= 1,
// consistent shapes, overflow-checked products within limits, eps finite.
#include <cstdio>
#include <string>

#include "host/cli.h"
#include "host/kernel_op.h"
#include "host/safetensors.h"

using namespace dtrt;

int main(int argc, char** argv) {
  Cli cli("dt-op", "Runs one runtime kernel on tensors from a safetensors file (the tensors of each OP: "
                   "the header of tools/dt_op_main.cc and docs/model.md).");
  std::string name, in_path, out_path, precision = "fp32";
  cli.choice("op", &name, {"msda", "layernorm", "gemm", "masked_attention"}, "the kernel to run").required();
  cli.inputs(&in_path, "the OP's input tensors (safetensors)").required();
  cli.out(&out_path, "OUT.safetensors", "the OP's outputs (safetensors)").required();
  cli.choice("--precision", &precision, {"fp32"}, "arithmetic (fp32 only)");
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  SafetensorsFile in;
  Status s = in.open(in_path);
  if (!s.ok()) { std::fprintf(stderr, "dt-op: %s\n", s.message); return 1; }
  SafetensorsWriter out;
  if (!(s = run_kernel_op(name, in, KernelOpLimits(), &out)).ok()) {
    std::fprintf(stderr, "dt-op %s: %s\n", name.c_str(), s.message);
    return 1;
  }
  if (!(s = out.write(out_path)).ok()) { std::fprintf(stderr, "dt-op: %s\n", s.message); return 1; }
  return 0;
}
