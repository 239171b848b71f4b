// The occupancy head: OccAdaptor, the transposed-conv stack, height FiLM, 3D refinement,
// the 1×1×1 classifier and the resampling to the occupancy grid (docs/model.md §7
// "Occupancy"; the PyTorch reference is tools/reference/decoder_ref.py). The OccAdaptor's
// plane [bev_h][bev_w][Co] is whole; everything after the upsampling runs in bands of
// output rows (along y; kOccBandRows by default): each band computes the volume rows its voxels sample
// (plus two rows per refinement block), so the upsampled volume never exists whole.
// A k = s = 2 transposed conv maps each input row to exactly two output rows, so the
// stack needs no halo.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "runtime/graph/heads.h"
#include "runtime/graph/decoder_tiles.h"
#include "runtime/graph/heads_exec.h"
#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/norm_act.h"

namespace dtrt {

using heads::MapRows;

namespace {
constexpr float kLnEps = 1e-5f;

struct RowRange {
  int64_t lo, hi;  // inclusive
  int64_t n() const { return hi - lo + 1; }
};

// The logit rows (along the upsampled y) the output rows [iy0, iy1) sample, and the volume
// rows they need with the refinement halo.
void band_rows(const ModelConfig& c, int64_t Hu, int64_t iy0, int64_t iy1, RowRange* logits, RowRange* vol) {
  int32_t a0, a1, b0, b1;
  float l;
  const double lo = static_cast<double>(c.occ_range[1]), hi = static_cast<double>(c.occ_range[4]);
  const double src_lo = static_cast<double>(c.pc_range[1]), src_hi = static_cast<double>(c.pc_range[4]);
  heads::occupancy_tap(c.occ_grid[1], lo, hi, Hu, src_lo, src_hi, iy0, &a0, &a1, &l);
  heads::occupancy_tap(c.occ_grid[1], lo, hi, Hu, src_lo, src_hi, iy1 - 1, &b0, &b1, &l);
  *logits = {a0, b1};
  const int64_t halo = 2 * static_cast<int64_t>(c.occ_refine);
  *vol = {std::max<int64_t>(0, a0 - halo), std::min<int64_t>(Hu - 1, b1 + halo)};
}

// Output rows [lo, hi] of one 3×3×3 conv of the volume band `in` (rows from in.row0) into
// out (the same row indexing), accumulated into out when `add`.
void conv3d_rows(const HeadCtx& ctx, const LinearW& l, const MapRows& in, int64_t S, RowRange rows, bool add,
                 float* col, float* chunk, float* out) {
  const int64_t C = l.out, K = 27 * in.C, per_row = in.W * S;
  const int64_t v0 = rows.lo * per_row, n = rows.n() * per_row;
  float* o = out + (rows.lo - in.row0) * per_row * C;
  for (int64_t p = 0; p < n; p += kHeadRows) {
    const int64_t m = std::min(kHeadRows, n - p);
    heads::im2col3x3x3_f32(in, S, v0 + p, m, col);
    if (!add) {
      ctx.linear(l, col, m, K, o + p * C, C);
    } else {
      ctx.linear(l, col, m, K, chunk, C);
      ctx.ks->add_f32(o + p * C, chunk, o + p * C, m * C);
    }
  }
}

RowRange shrink(RowRange r, int64_t H) { return {r.lo == 0 ? 0 : r.lo + 1, r.hi == H - 1 ? r.hi : r.hi - 1}; }

}  // namespace

OccHeadPlan plan_occ_head(const ModelConfig& c, int64_t band, int64_t workers) {
  OccHeadPlan p{};
  p.band = band < 1 ? 1 : band;
  p.Hb = c.bev_h, p.Wb = c.bev_w, p.Hu = p.Hb << c.occ_up, p.Wu = p.Wb << c.occ_up;
  p.S = kOccSlices, p.Cv = c.occ_vol_dim, p.X = c.occ_grid[0], p.Y = c.occ_grid[1], p.Z = c.occ_grid[2];
  p.band_rows = 1;
  for (int64_t iy0 = 0; iy0 < p.Y; iy0 += p.band) {
    RowRange lg, vol;
    band_rows(c, p.Hu, iy0, std::min(p.Y, iy0 + p.band), &lg, &vol);
    p.band_rows = std::max(p.band_rows, vol.n());
  }
  const int64_t Co = c.occ_dim, E = int64_t{c.tok_patch} * c.tok_patch * Co, rows = p.band_rows + 2;
  int64_t up_rows = 0, up_map = 0;
  for (uint32_t i = 0; i < c.occ_up; ++i) {
    const int64_t w = p.Wb << i, cn = cfg_occ_channels(c, i + 1);
    up_rows = std::max(up_rows, rows * w * 4 * cn);
    up_map = std::max(up_map, rows * 2 * w * cn);
  }
  const int64_t vol = p.band_rows * p.Wu * p.S * p.Cv;
  ScratchCarve shared, k;
  p.plane = shared.take(p.Hb * p.Wb * Co);
  p.plane_tmp = shared.take(p.Hb * p.Wb * Co);
  p.ln = k.take(kHeadRows * c.c_tok);
  p.e = k.take(kHeadRows * E);
  p.up_rows = k.take(up_rows);
  p.up_a = k.take(up_map);
  p.up_b = k.take(up_map);
  p.vol = k.take(vol);
  p.vol_g = k.take(c.occ_refine ? vol : 0);
  p.vol_t = k.take(c.occ_refine ? vol : 0);
  p.col = k.take(c.occ_refine ? kHeadRows * 27 * p.Cv : 0);
  p.logits = k.take(std::max(p.band_rows * p.Wu * p.S * kOccClasses, kHeadRows * p.Cv));  // also the 3D conv chunk
  p.workers = workers < 1 ? 1 : workers;
  p.slice = k.total;
  p.total = shared.total + p.workers * p.slice;
  return p;
}

int64_t occ_film_floats(const ModelConfig& c) { return int64_t{kOccSlices} * 2 * c.occ_vol_dim; }
int64_t occ_axes_floats(const ModelConfig& c) {
  return heads::occupancy_axes_floats(c.occ_grid[0], c.occ_grid[1], c.occ_grid[2]);
}

void init_occ_tables(const ModelConfig& c, const OccHeadW& w, float* film, float* axes) {
  // FiLM: the slice's normalised height t_k = (k + 0.5)/S through Fourier features and a
  // two-layer MLP; (γ_k, β_k) = the first and second Cv outputs.
  const int64_t Cv = c.occ_vol_dim, H = kFilmHidden, nf = 2 * kFilmFreqs;
  for (uint32_t k = 0; k < kOccSlices; ++k) {
    const double t = (k + 0.5) / kOccSlices;
    float feat[2 * kFilmFreqs], hid[kFilmHidden];
    for (uint32_t j = 0; j < kFilmFreqs; ++j) {
      feat[j] = static_cast<float>(std::sin(std::ldexp(M_PI, static_cast<int>(j)) * t));
      feat[kFilmFreqs + j] = static_cast<float>(std::cos(std::ldexp(M_PI, static_cast<int>(j)) * t));
    }
    ref::linear_f32(feat, 1, nf, nf, w.film_fc1.w, w.film_fc1.b, H, hid, H);
    ref::gelu_f32(hid, H);
    ref::linear_f32(hid, 1, H, H, w.film_fc2.w, w.film_fc2.b, 2 * Cv, film + k * 2 * Cv, 2 * Cv);
  }
  const int64_t X = c.occ_grid[0], Y = c.occ_grid[1], Z = c.occ_grid[2];
  const int64_t Hu = int64_t{c.bev_h} << c.occ_up, Wu = int64_t{c.bev_w} << c.occ_up;
  int32_t* ix = reinterpret_cast<int32_t*>(axes);
  float* lw = axes + 2 * (X + Y + Z);
  double r[6], pc[6];  // the axes are computed in double
  for (int i = 0; i < 6; ++i) r[i] = static_cast<double>(c.occ_range[i]), pc[i] = static_cast<double>(c.pc_range[i]);
  heads::occupancy_axis(X, r[0], r[3], Wu, pc[0], pc[3], ix, ix + X, lw);
  heads::occupancy_axis(Y, r[1], r[4], Hu, pc[1], pc[4], ix + 2 * X, ix + 2 * X + Y, lw + X);
  heads::occupancy_axis(Z, r[2], r[5], kOccSlices, pc[2], pc[5], ix + 2 * (X + Y), ix + 2 * (X + Y) + Z, lw + X + Y);
}

namespace {

// OccAdaptor: LN + Linear per token, unpatchified into the BEV plane; DW + PW + GELU. Tasks:
// chunks of tokens, then bands of plane rows (the depthwise conv reads its neighbours' rows,
// so the pointwise Linear that overwrites the plane waits for all of it).
void occ_adaptor(const HeadPool& pool, const ModelConfig& c, const OccHeadW& w, const OccHeadPlan& P,
                 const float* scene, float* s) {
  const int64_t D = c.c_tok, p = c.tok_patch, Co = c.occ_dim, E = p * p * Co, Hb = P.Hb, Wb = P.Wb;
  float* plane = s + P.plane;
  pool.for_each(static_cast<int>((kSceneTokens + kHeadRows - 1) / kHeadRows), [&](int t, int wk, const HeadCtx& ctx) {
    float* ws = s + P.slice_at(wk);
    const int64_t r = t * kHeadRows, m = std::min(kHeadRows, kSceneTokens - r);
    ctx.ks->layernorm_f32(scene + r * D, m, D, w.norm.g, w.norm.b, kLnEps, ws + P.ln);
    ctx.linear(w.proj, ws + P.ln, m, D, ws + P.e, E);
    for (int64_t i = 0; i < m; ++i) {
      const int64_t ti = (r + i) / kTokGrid, tj = (r + i) % kTokGrid;
      for (int64_t dy = 0; dy < p; ++dy)
        std::memcpy(plane + ((p * ti + dy) * Wb + p * tj) * Co, ws + P.e + i * E + dy * p * Co,
                    static_cast<size_t>(p * Co) * sizeof(float));
    }
  });
  const int64_t rows = 4;  // plane rows per task
  const int tasks = static_cast<int>((Hb + rows - 1) / rows);
  pool.for_each(tasks, [&](int t, int, const HeadCtx& ctx) {
    const int64_t y0 = t * rows, y1 = std::min(Hb, y0 + rows);
    heads::depthwise_conv3x3_rows(*ctx.ks, heads::whole_map(plane, Hb, Wb, Co), w.dw.w, w.dw.b, y0, y1,
                                  s + P.plane_tmp + y0 * Wb * Co);
  });
  pool.for_each(tasks, [&](int t, int, const HeadCtx& ctx) {
    const int64_t y0 = t * rows, y1 = std::min(Hb, y0 + rows), at = y0 * Wb * Co;
    ctx.linear(w.pw, s + P.plane_tmp + at, (y1 - y0) * Wb, Co, plane + at, Co);
    ctx.ks->gelu_f32(plane + at, (y1 - y0) * Wb * Co);
  });
}

// Output rows [iy0, iy1) of the occupancy from the plane, in the slice `ws` of one worker.
void occ_band(const HeadCtx& ctx, const ModelConfig& c, const OccHeadW& w, const OccHeadPlan& P, const float* film,
              const heads::OccAxes& ax, const float* plane, float* ws, int64_t iy0, int64_t iy1, float* occ) {
  const int64_t Co = c.occ_dim, Wb = P.Wb, S = P.S, Cv = P.Cv, Hu = P.Hu, Wu = P.Wu, K = kOccClasses;
  const int64_t n_up = c.occ_up, per_row = Wu * S;  // voxels per volume row
  float *vol = ws + P.vol, *g = ws + P.vol_g, *t = ws + P.vol_t, *lg = ws + P.logits;
  RowRange lgr, vr;
  band_rows(c, Hu, iy0, iy1, &lgr, &vr);
  // The transposed-conv stack on exactly the rows this band needs.
  const float* u = plane;
  int64_t u_row0 = 0, cu = Co;
  for (int64_t i = 0; i < n_up; ++i) {
    const int64_t lo = vr.lo >> (n_up - i), hi = vr.hi >> (n_up - i), wi = Wb << i, cn = cfg_occ_channels(c, i + 1);
    float* dst = ws + (i % 2 == 0 ? P.up_a : P.up_b);
    ctx.linear(w.up[i], u + (lo - u_row0) * wi * cu, (hi - lo + 1) * wi, cu, ws + P.up_rows, 4 * cn);
    heads::upsample2x2_scatter_f32(ws + P.up_rows, hi - lo + 1, wi, cn, dst);
    ctx.ks->gelu_f32(dst, 2 * (hi - lo + 1) * 2 * wi * cn);
    u = dst, u_row0 = 2 * lo, cu = cn;
  }
  // Height FiLM: slice k of cell (y, x) is GELU(u·(1 + γ_k) + β_k).
  for (int64_t y = vr.lo; y <= vr.hi; ++y)
    for (int64_t x = 0; x < Wu; ++x) {
      const float* uc = u + ((y - u_row0) * Wu + x) * Cv;
      for (int64_t k = 0; k < S; ++k) {
        const float* gb = film + k * 2 * Cv;
        float* v = vol + (((y - vr.lo) * Wu + x) * S + k) * Cv;
        for (int64_t ch = 0; ch < Cv; ++ch) v[ch] = uc[ch] * (1.0f + gb[ch]) + gb[Cv + ch];
      }
    }
  ctx.ks->gelu_f32(vol, vr.n() * per_row * Cv);
  // 3D refinement: v += conv2(GELU(conv1(GELU(v)))); each conv shrinks the valid rows by one.
  RowRange valid = vr;
  for (uint32_t b = 0; b < c.occ_refine; ++b) {
    const int64_t off = (valid.lo - vr.lo) * per_row * Cv, cnt = valid.n() * per_row * Cv;
    std::memcpy(g + off, vol + off, static_cast<size_t>(cnt) * sizeof(float));
    ctx.ks->gelu_f32(g + off, cnt);
    const RowRange r1 = shrink(valid, Hu), r2 = shrink(r1, Hu);
    conv3d_rows(ctx, w.refine[b][0], MapRows{g, vr.lo, vr.n(), Hu, Wu, Cv}, S, r1, false, ws + P.col, lg, t);
    ctx.ks->gelu_f32(t + (r1.lo - vr.lo) * per_row * Cv, r1.n() * per_row * Cv);
    conv3d_rows(ctx, w.refine[b][1], MapRows{t, vr.lo, vr.n(), Hu, Wu, Cv}, S, r2, true, ws + P.col, lg, vol);
    valid = r2;
  }
  // The 1×1×1 classifier on the sampled rows, then the trilinear resampling of the band.
  ctx.linear(w.cls, vol + (lgr.lo - vr.lo) * per_row * Cv, lgr.n() * per_row, Cv, lg, K);
  heads::resample_occupancy_rows(*ctx.ks, MapRows{lg, lgr.lo, lgr.n(), Hu, Wu, S * K}, K, ax, P.X, P.Y, P.Z, iy0, iy1,
                                 occ);
}

}  // namespace

void run_occ_head(const HeadPool& pool, const ModelConfig& c, const OccHeadW& w, const OccHeadPlan& P,
                  const float* film, const float* axes, const float* scene, float* s, float* occ) {
  occ_adaptor(pool, c, w, P, scene, s);
  const heads::OccAxes ax = heads::occupancy_axes_view(axes, P.X, P.Y, P.Z);
  const int bands = static_cast<int>((P.Y + P.band - 1) / P.band);
  pool.for_each(bands, [&](int b, int wk, const HeadCtx& ctx) {
    const int64_t iy0 = b * P.band, iy1 = std::min(P.Y, iy0 + P.band);
    occ_band(ctx, c, w, P, film, ax, s + P.plane, s + P.slice_at(wk), iy0, iy1, occ);
  });
}

}  // namespace dtrt
