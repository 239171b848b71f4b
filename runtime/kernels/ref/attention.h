// Reference scaled dot-product attention for one head (fp32, scalar):
//   out[i, :] = Σ_j softmax_j(q[i]·k[j] · scale) · v[j, :]
// q [nq, hd], k [nk, hd], v [nk, hd], out [nq, hd], each with its own row stride
// (elements) so heads can be read in place from a packed qkv buffer.
// scores is scratch for nk floats. nk == 0 gives zero rows.
#pragma once
#include <cstdint>

namespace dtrt {
namespace ref {

void attention_head_f32(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v, int64_t ldv,
                        int64_t nq, int64_t nk, int64_t hd, float scale, float* scores, float* out, int64_t ldo);

}  // namespace ref
}  // namespace dtrt
