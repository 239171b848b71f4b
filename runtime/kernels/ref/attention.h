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

// The int8 attention of one head (the ViT of an int8 model; docs/quantization.md):
//   keys    per row:     sk_j = max|k_j|/127, kq = quantize_s8(k / sk_j)
//   values  per channel: sv_d = max_j|v_jd|/127, vq = quantize_s8(v / sv_d)
//   queries per block of kAttnBlockS8 rows: sq = max|q_block|/127 (1 when 0), qq = quantize_s8(q / sq)
//   s_ij  = float(Σ_d qq_id·kq_jd) · (sq·sk_j)
//   e_ij  = exp(s_ij·scale − max_j s_ij·scale)            (the largest e of a row is 1)
//   pq_ij = quantize_s8(e_ij · 127)                        (0…127)
//   out_id = (float(Σ_j pq_ij·vq_jd) · sv_d) · (1 / float(Σ_j pq_ij))
// Both products are int8 × int8 with int32 sums, as the int8 Linears. (An all-zero key row
// or value channel has scale 0 and q 0.) scratch: 2·nk + hd + ⌈nk·hd/2⌉ floats.
constexpr int64_t kAttnBlockS8 = 64;

// The queries' int8 scale of one block of the int8 attentions: max|q| / 127 over `rows` rows
// of hd, 1 when all are 0.
float query_block_scale_s8(const float* q, int64_t ldq, int64_t rows, int64_t hd);

// The int8 attentions' last step, from P·[V | 1]: o holds `rows` rows of hd + 1 floats whose
// last is Σ pq; out[i][d] = o[i][d] · (1 / o[i][hd]), zeros when Σ pq ≤ 0.
void divide_by_weight_sum(const float* o, int64_t rows, int64_t hd, float* out, int64_t ldo);

// The values' per-channel int8 of the int8 attentions: sv[d] = max_j|v_jd|/127 over the nk
// rows of v, vq(j, d) = quantize_s8(v_jd / sv[d]) stored at vq[j·sj + d·sd] (sj = hd, sd = 1
// keeps v's layout; sj = 1, sd = nk stores it transposed). An all-zero channel: sv 0, q 0.
void quantize_value_channels_s8(const float* v, int64_t ldv, int64_t nk, int64_t hd, int8_t* vq, int64_t sj,
                                int64_t sd, float* sv);
void attention_head_s8(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v, int64_t ldv,
                       int64_t nq, int64_t nk, int64_t hd, float scale, float* scratch, float* out, int64_t ldo);

}  // namespace ref
}  // namespace dtrt
