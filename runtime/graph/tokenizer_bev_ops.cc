// The tokenizer's BEV-side ops (docs/model.md §4, §5): the cross-attention's value maps,
// the deformable self- and cross-attention, the FFN and the patchify to scene tokens. Each
// takes its scratch parts from the op's own layout in runtime/graph/tokenizer_ops.h, the
// same one the planner sized the buffer with.
#include <cstring>

#include "runtime/graph/tokenizer.h"
#include "runtime/graph/tokenizer_ops.h"
#include "runtime/kernels/quant_types.h"
#include "runtime/kernels/ref/msda.h"

namespace dtrt {

using ref::Act;
using tok::chunks;
using tok::kRows;
using tok::min64;

// The BEV query table widened to fp32 (it may be stored bf16).
void Tokenizer::exec_query_init(const Node& n) {
  const LinearW& t = w_.bev_embedding_q;
  float* q = f(n.out);
  const int64_t count = t.out * t.in;
  if (t.dtype == DType::kBF16) {
    const uint16_t* src = static_cast<const uint16_t*>(t.data);
    for (int64_t i = 0; i < count; ++i) q[i] = bf16_to_f32(src[i]);
  } else {
    std::memcpy(q, t.data, static_cast<size_t>(count) * sizeof(float));
  }
}

void Tokenizer::exec_value_input(const Node& n) {
  const ModelConfig& c = cfg_;
  const int64_t C = c.c_bev, keys = mem_.dim(n.out, 1);
  float* out = f(n.out);
  for (uint32_t cam = 0; cam < c.n_cams; ++cam)
    for (int l = 0; l < 4; ++l) {
      const int64_t hw = static_cast<int64_t>(level_hw_[2 * l]) * level_hw_[2 * l + 1];
      const float* src = f(n.in[l]) + cam * hw * C;
      for (int64_t i = 0; i < hw; ++i) {
        float* o = out + (cam * keys + level_start_[l] + i) * C;
        for (int64_t ch = 0; ch < C; ++ch)
          o[ch] = src[i * C + ch] + w_.cams_embeds[cam * C + ch] + w_.level_embeds[l * C + ch];
      }
    }
}

// The value projection of a deformable attention, written HEAD-MAJOR: out [H][rows][hd],
// the layout the tiled MSDA kernels read. Tasks: row chunks; each computes its rows [m][C]
// into its worker's part of the scratch (`s`, part at `part`: [2·kLinearChunkM][C]) and
// scatters them.
void Tokenizer::value_proj_hm(const LinearW& l, const float* x, int64_t rows, int64_t heads, float* out,
                              float* scratch, const tok::ScratchShape& s, int64_t part) {
  const int64_t C = l.out, hd = C / heads, step = 2 * kern::kLinearChunkM;
  parallel(static_cast<int>(chunks(rows, step)), [&](int t, int wk) {
    const int64_t r = t * step, m = min64(rows - r, step);
    float* y = s.worker_part(scratch, wk, part);
    linear(l, x + r * C, m, C, y, C, Act::kNone, wk);
    for (int64_t h = 0; h < heads; ++h)
      for (int64_t i = 0; i < m; ++i)
        std::memcpy(out + (h * rows + r + i) * hd, y + i * C + h * hd, static_cast<size_t>(hd) * sizeof(float));
  });
}

// Per camera, the cross-attention's values: head-major [H][keys][hd].
void Tokenizer::exec_value_proj(const Node& n) {
  const ModelConfig& c = cfg_;
  const int64_t keys = mem_.dim(n.out, 1), C = c.c_bev;
  const tok::ValueProjScratch s = tok::value_proj_scratch(c, workers());
  for (uint32_t cam = 0; cam < c.n_cams; ++cam)
    value_proj_hm(w_.layers[n.index].ca_value, f(n.in[0]) + cam * keys * C, keys, c.ca_heads,
                  f(n.out) + cam * keys * C, f(n.scratch), s.s, s.rows);
}

// BEV deformable self-attention (docs/model.md §4, step 1), rows in chunks of kRows.
void Tokenizer::exec_self_attn(const Node& n) {
  const ModelConfig& c = cfg_;
  const EncLayerW& e = w_.layers[n.index];
  const int64_t N = cfg_bev_cells(c), C = c.c_bev, H = c.sa_heads, P = c.sa_points, hd = C / H;
  const tok::SelfAttnScratch s = tok::self_attn_scratch(c, workers());
  const float* query = f(n.in[0]);
  float* out = f(n.out);
  float* sc = f(n.scratch);
  float* val = s.s.shared_part(sc, s.values);  // [H][N][hd] head-major values
  value_proj_hm(e.sa_value, query, N, H, val, sc, s.s, s.proj);
  const int32_t hw[2] = {static_cast<int32_t>(c.bev_h), static_cast<int32_t>(c.bev_w)};
  const int64_t start[1] = {0};
  const ref::MsdaLevels lv{1, hw, start};
  parallel(static_cast<int>(chunks(N, kRows)), [&](int t, int wk) {
    const int64_t r = t * kRows, m = min64(N - r, kRows);
    float* qpos = s.s.worker_part(sc, wk, s.qpos);  // [kRows][C]
    float* samp = s.s.worker_part(sc, wk, s.samp);  // [kRows][C]
    float* off = s.s.worker_part(sc, wk, s.off);    // [kRows][H·P·2]
    float* aw = s.s.worker_part(sc, wk, s.aw);      // [kRows][H·P]
    float* loc = s.s.worker_part(sc, wk, s.loc);    // [kRows][H·P·2]
    ks_->add_f32(query + r * C, bev_pos_ + r * C, qpos, m * C);
    linear(e.sa_offsets, qpos, m, C, off, H * P * 2, Act::kNone, wk);
    linear(e.sa_weights, qpos, m, C, aw, H * P, Act::kNone, wk);
    ks_->softmax_f32(aw, m * H, P, P, 1.0f);
    for (int64_t i = 0; i < m; ++i) {
      const int64_t cell = r + i, h = cell / c.bev_w, w = cell % c.bev_w;
      const float rx = (static_cast<float>(w) + 0.5f) / static_cast<float>(c.bev_w);
      const float ry = (static_cast<float>(h) + 0.5f) / static_cast<float>(c.bev_h);
      for (int64_t k = 0; k < H * P; ++k) {
        loc[(i * H * P + k) * 2] = rx + off[(i * H * P + k) * 2] / static_cast<float>(c.bev_w);
        loc[(i * H * P + k) * 2 + 1] = ry + off[(i * H * P + k) * 2 + 1] / static_cast<float>(c.bev_h);
      }
    }
    ks_->msda_hm_f32(val, N, lv, H, hd, loc, aw, m, P, samp, false);
    linear(e.sa_output, samp, m, C, out + r * C, C, Act::kNone, wk);
    ks_->add_f32(out + r * C, query + r * C, out + r * C, m * C);
    ks_->layernorm_f32(out + r * C, m, C, e.norms[0].g, e.norms[0].b, tok::kLnEps, out + r * C);
  });
}

// Cameras that see the cell and delivered this frame (count_ when all did).
uint32_t Tokenizer::cameras_seeing(int64_t cell) const {
  if (camera_valid_ == 0xffffffffu) return count_[cell];
  const int64_t N = cfg_bev_cells(cfg_);
  uint32_t seen = 0;
  for (uint32_t cam = 0; cam < cfg_.n_cams; ++cam) seen += vis_[cam * N + cell] & (camera_valid_ >> cam & 1u);
  return seen;
}

// Spatial cross-attention (docs/model.md §4, step 2): each cell samples every camera that
// sees it, around that camera's projections of the cell's pillar anchors. Queries are
// processed in tiles of kRows cells; per tile and camera the visible cells are gathered
// and sampled together from that camera's head-major value maps ([H][keys][hd]).
void Tokenizer::exec_cross_attn(const Node& n) {
  const ModelConfig& c = cfg_;
  const EncLayerW& e = w_.layers[n.index];
  const int64_t N = cfg_bev_cells(c), C = c.c_bev, H = c.ca_heads, L = c.ca_levels, P = c.ca_points;
  const int64_t Z = c.z_anchors, hd = C / H, HLP = H * L * P;
  const int64_t keys = mem_.dim(n.in[1], 1);
  const tok::CrossAttnScratch s = tok::cross_attn_scratch(c, workers());
  const float* query = f(n.in[0]);
  const float* value = f(n.in[1]);  // [n_cams][H][keys][hd]
  float* out = f(n.out);
  const ref::MsdaLevels lv{static_cast<int>(L), level_hw_, level_start_};
  // off / (W_l, H_l) as a product with the reciprocal (within an ulp of the division).
  float inv_wh[2 * kFpnLevels];  // ca_levels == kFpnLevels (validate_config)
  ref::level_reciprocals(level_hw_, L, inv_wh);
  parallel(static_cast<int>(chunks(N, kRows)), [&](int t, int wk) {
    const int64_t r = t * kRows, m = min64(N - r, kRows);
    float* sc = f(n.scratch);
    float* qpos = s.s.worker_part(sc, wk, s.qpos);    // [kRows][C]
    float* slots = s.s.worker_part(sc, wk, s.slots);  // [kRows][C]
    float* samp = s.s.worker_part(sc, wk, s.samp);    // [kRows][C] one camera's visible cells
    float* off = s.s.worker_part(sc, wk, s.off);      // [kRows][HLP·2]
    float* aw = s.s.worker_part(sc, wk, s.aw);        // [kRows][HLP]
    float* loc = s.s.worker_part(sc, wk, s.loc);      // [kRows][HLP·2] one camera's visible cells
    float* awc = s.s.worker_part(sc, wk, s.awc);      // [kRows][HLP]
    int32_t* idx = reinterpret_cast<int32_t*>(s.s.worker_part(sc, wk, s.idx));  // [kRows]
    ks_->add_f32(query + r * C, bev_pos_ + r * C, qpos, m * C);
    linear(e.ca_offsets, qpos, m, C, off, HLP * 2, Act::kNone, wk);
    linear(e.ca_weights, qpos, m, C, aw, HLP, Act::kNone, wk);
    ks_->softmax_f32(aw, m * H, L * P, L * P, 1.0f);  // jointly over levels × points, per head
    for (int64_t i = 0; i < m * C; ++i) slots[i] = 0.0f;
    for (uint32_t cam = 0; cam < c.n_cams; ++cam) {
      if (!(camera_valid_ >> cam & 1u)) continue;
      int64_t nv = 0;
      for (int64_t i = 0; i < m; ++i) {
        const int64_t cell = r + i;
        if (!vis_[cam * N + cell]) continue;
        kern::ca_locations(*ks_, ref_cam_ + (cam * N + cell) * Z * 2, Z, off + i * HLP * 2, H, L, P, inv_wh,
                           loc + nv * HLP * 2);
        std::memcpy(awc + nv * HLP, aw + i * HLP, static_cast<size_t>(HLP) * sizeof(float));
        idx[nv++] = static_cast<int32_t>(i);
      }
      if (nv == 0) continue;
      ks_->msda_hm_f32(value + cam * keys * C, keys, lv, H, hd, loc, awc, nv, P, samp, false);
      for (int64_t v = 0; v < nv; ++v) ks_->add_f32(slots + idx[v] * C, samp + v * C, slots + idx[v] * C, C);
    }
    for (int64_t i = 0; i < m; ++i) {  // the mean over the cameras that see the cell (x / 1 is x: skipped)
      const uint32_t seen = cameras_seeing(r + i);
      if (seen <= 1) continue;
      const float cnt = static_cast<float>(seen);
      for (int64_t ch = 0; ch < C; ++ch) slots[i * C + ch] /= cnt;
    }
    linear(e.ca_output, slots, m, C, out + r * C, C, Act::kNone, wk);
    ks_->add_f32(out + r * C, query + r * C, out + r * C, m * C);
    ks_->layernorm_f32(out + r * C, m, C, e.norms[1].g, e.norms[1].b, tok::kLnEps, out + r * C);
  });
}

void Tokenizer::exec_ffn(const Node& n) {
  const ModelConfig& c = cfg_;
  const EncLayerW& e = w_.layers[n.index];
  const int64_t N = cfg_bev_cells(c), C = c.c_bev, F = c.ffn_dim;
  const tok::FfnScratch s = tok::ffn_scratch(c, workers());
  const float* x = f(n.in[0]);
  float* out = f(n.out);
  const LinearW* ls[2] = {&e.ffn1, &e.ffn2};
  const int8_t* packed[2];
  prepack(n, s.s, ls, s.packed, 2, packed);
  parallel(static_cast<int>(chunks(N, kRows)), [&](int t, int wk) {
    const int64_t r = t * kRows, m = min64(N - r, kRows);
    float* hid = s.s.worker_part(f(n.scratch), wk, s.hidden);  // [kRows][F]
    linear(e.ffn1, x + r * C, m, C, hid, F, Act::kRelu, wk, packed[0]);
    linear(e.ffn2, hid, m, F, out + r * C, C, Act::kNone, wk, packed[1]);
    ks_->add_f32(out + r * C, x + r * C, out + r * C, m * C);
    ks_->layernorm_f32(out + r * C, m, C, e.norms[2].g, e.norms[2].b, tok::kLnEps, out + r * C);
  });
}

// Conv2d(C → c_tok, p×p, stride p): gather each patch in (c, dy, dx) order, one Linear over
// a row of 32 tokens. Tasks: token rows. int8 weights are packed once per frame (they were
// repacked for each of the 32 rows: 32 × 1.5 MB, ecu).
void Tokenizer::exec_patchify(const Node& n) {
  const ModelConfig& c = cfg_;
  const int64_t C = c.c_bev, p = c.tok_patch, W = c.bev_w, K = C * p * p;
  const tok::PatchifyScratch s = tok::patchify_scratch(c, workers());
  const LinearW* ls[1] = {&w_.patchify};
  const int8_t* packed[1];
  prepack(n, s.s, ls, &s.packed, 1, packed);
  const float* bev = f(n.in[0]);
  parallel(static_cast<int>(kTokGrid), [&](int i, int wk) {
    float* g = s.s.worker_part(f(n.scratch), wk, s.patches);  // [32][C·p·p]
    for (uint32_t j = 0; j < kTokGrid; ++j)
      for (int64_t ch = 0; ch < C; ++ch)
        for (int64_t dy = 0; dy < p; ++dy)
          for (int64_t dx = 0; dx < p; ++dx)
            g[j * K + (ch * p + dy) * p + dx] = bev[((p * i + dy) * W + p * j + dx) * C + ch];
    linear(w_.patchify, g, kTokGrid, K, f(n.out) + i * kTokGrid * c.c_tok, c.c_tok, Act::kNone, wk, packed[0]);
  });
}

}  // namespace dtrt
