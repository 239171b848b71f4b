#include "host/kernel_op.h"

#include <cmath>
#include <cstring>
#include <initializer_list>
#include <new>
#include <vector>

#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/masked_attention.h"
#include "runtime/kernels/ref/msda.h"
#include "runtime/kernels/ref/norm_act.h"

namespace dtrt {

namespace {

Status bad(const char* fmt, const char* a = "", const char* b = "") {
  return make_status(StatusCode::kInvalidArgument, fmt, a, b);
}

// a·b·…, false when the product leaves [0, limit].
bool product_within(std::initializer_list<int64_t> dims, int64_t limit, int64_t* out) {
  int64_t p = 1;
  for (int64_t d : dims) {
    if (d < 0 || (d > 0 && p > limit / d)) return false;
    p *= d;
  }
  *out = p;
  return p <= limit;
}

// The OP's input tensors, copied into aligned storage once their dtype and shape are checked.
class Inputs {
 public:
  Inputs(const SafetensorsFile& in, const KernelOpLimits& lim) : in_(in), lim_(lim) {}

  // rank -1: any rank >= 1. Every dimension must be >= 1, but for `may_be_empty` (gemm's K).
  Status get(const char* name, DType dt, int rank, std::vector<int64_t>* shape, std::vector<uint8_t>* data,
             int may_be_empty = -1) {
    const SafeTensor* t = in_.find(name);
    if (t == nullptr) return bad("missing input tensor '%s'", name);
    return take(*t, name, dt, rank, shape, data, may_be_empty);
  }
  // *given false (and Ok) when the tensor is absent.
  Status get_optional(const char* name, DType dt, int rank, std::vector<int64_t>* shape, std::vector<uint8_t>* data,
                      bool* given) {
    const SafeTensor* t = in_.find(name);
    *given = t != nullptr;
    return t ? take(*t, name, dt, rank, shape, data) : Status::Ok();
  }
  const KernelOpLimits& limits() const { return lim_; }

 private:
  Status take(const SafeTensor& t, const char* name, DType dt, int rank, std::vector<int64_t>* shape,
              std::vector<uint8_t>* data, int may_be_empty = -1) {
    if (t.dtype != dt) return bad("'%s' must be %s", name, dtype_traits(dt).name);
    if ((rank >= 0 && static_cast<int>(t.shape.size()) != rank) || (rank < 0 && t.shape.empty()))
      return bad("'%s' has the wrong number of dimensions", name);
    for (size_t i = 0; i < t.shape.size(); ++i)
      if (t.shape[i] < 1 && static_cast<int>(i) != may_be_empty)
        return bad("'%s' has an empty dimension: every dimension must be >= 1", name);
    *shape = t.shape;
    data->assign(t.data, t.data + t.nbytes);
    return Status::Ok();
  }
  const SafetensorsFile& in_;
  const KernelOpLimits& lim_;
};

template <typename T>
T* as(std::vector<uint8_t>& v) { return reinterpret_cast<T*>(v.data()); }

Status too_big(const char* what) { return bad("%s is too large (more than the OP's limit of elements or work)", what); }

Status run_msda(Inputs& in, SafetensorsWriter* out) {
  std::vector<int64_t> vs, ss, ls, ws;
  std::vector<uint8_t> value, shapes, loc, aw;
  DTRT_RETURN_IF_ERROR(in.get("value", DType::kF32, 4, &vs, &value));
  DTRT_RETURN_IF_ERROR(in.get("spatial_shapes", DType::kI64, 2, &ss, &shapes));
  DTRT_RETURN_IF_ERROR(in.get("sampling_locations", DType::kF32, 6, &ls, &loc));
  DTRT_RETURN_IF_ERROR(in.get("attention_weights", DType::kF32, 5, &ws, &aw));
  const int64_t bs = vs[0], keys = vs[1], heads = vs[2], hd = vs[3], L = ss[0];
  if (ss[1] != 2 || L > 16) return bad("spatial_shapes must be [L, 2] with 1 <= L <= 16");
  const int64_t nq = ls[1], P = ls[4];
  if (ls[0] != bs || ls[2] != heads || ls[3] != L || ls[5] != 2)
    return bad("sampling_locations must be [bs, nq, heads, L, P, 2] matching value and spatial_shapes");
  if (ws != std::vector<int64_t>{bs, nq, heads, L, P}) return bad("attention_weights must be [bs, nq, heads, L, P]");
  const int64_t lim = in.limits().max_elements;
  int64_t n_out = 0, work = 0;
  if (!product_within({bs, nq, heads, hd}, lim, &n_out)) return too_big("out [bs, nq, heads*hd]");
  if (!product_within({bs, nq, heads, L, P, hd}, in.limits().max_work, &work)) return too_big("msda");
  std::vector<int32_t> hw(static_cast<size_t>(2 * L));
  std::vector<int64_t> start(static_cast<size_t>(L));
  int64_t total = 0;
  for (int64_t l = 0; l < L; ++l) {
    const int64_t h = as<int64_t>(shapes)[2 * l], w = as<int64_t>(shapes)[2 * l + 1];
    if (h < 1 || w < 1 || h > (1 << 20) || w > (1 << 20)) return bad("spatial_shapes entries must be in [1, 2^20]");
    hw[2 * l] = static_cast<int32_t>(h), hw[2 * l + 1] = static_cast<int32_t>(w);
    start[l] = total;
    total += h * w;  // <= 16 · 2^40: no overflow
  }
  if (total != keys) return bad("value n_keys != sum of H*W over spatial_shapes");
  std::vector<float> o(static_cast<size_t>(n_out));
  const ref::MsdaLevels lv{static_cast<int>(L), hw.data(), start.data()};
  for (int64_t b = 0; b < bs; ++b)
    ref::msda_f32(as<float>(value) + b * keys * heads * hd, lv, heads, hd, as<float>(loc) + b * nq * heads * L * P * 2,
                  as<float>(aw) + b * nq * heads * L * P, nq, P, o.data() + b * nq * heads * hd, false);
  out->add("out", DType::kF32, {bs, nq, heads * hd}, o.data(), o.size() * sizeof(float));
  return Status::Ok();
}

Status run_layernorm(Inputs& in, SafetensorsWriter* out) {
  std::vector<int64_t> xs, ws, bs, es;
  std::vector<uint8_t> x, w, b, e;
  DTRT_RETURN_IF_ERROR(in.get("x", DType::kF32, -1, &xs, &x));
  DTRT_RETURN_IF_ERROR(in.get("weight", DType::kF32, 1, &ws, &w));
  DTRT_RETURN_IF_ERROR(in.get("bias", DType::kF32, 1, &bs, &b));
  bool has_eps = false;
  DTRT_RETURN_IF_ERROR(in.get_optional("eps", DType::kF32, 1, &es, &e, &has_eps));
  float eps = 1e-5f;
  if (has_eps) {
    if (es[0] != 1) return bad("eps must be f32 [1]");
    eps = as<float>(e)[0];
    if (!std::isfinite(eps) || eps < 0) return bad("eps must be a finite number >= 0");
  }
  const int64_t C = xs.back();
  if (ws[0] != C || bs[0] != C) return bad("weight and bias must be [C] with C = last dim of x");
  const int64_t n = static_cast<int64_t>(x.size() / sizeof(float));
  if (n > in.limits().max_elements) return too_big("x");
  std::vector<float> o(static_cast<size_t>(n));
  ref::layernorm_f32(as<float>(x), n / C, C, as<float>(w), as<float>(b), eps, o.data());
  out->add("out", DType::kF32, xs, o.data(), o.size() * sizeof(float));
  return Status::Ok();
}

Status run_gemm(Inputs& in, SafetensorsWriter* out) {
  std::vector<int64_t> as_, bs, cs;
  std::vector<uint8_t> a, b, bias;
  // K = 0 is an empty sum (out = bias); M and N must be >= 1.
  DTRT_RETURN_IF_ERROR(in.get("a", DType::kF32, 2, &as_, &a, 1));
  DTRT_RETURN_IF_ERROR(in.get("b", DType::kF32, 2, &bs, &b, 0));
  const int64_t M = as_[0], K = as_[1], N = bs[1];
  if (bs[0] != K) return bad("a is [M, K] and b must be [K, N]");
  bool has_bias = false;
  DTRT_RETURN_IF_ERROR(in.get_optional("bias", DType::kF32, 1, &cs, &bias, &has_bias));
  if (has_bias && cs[0] != N) return bad("bias must be [N]");
  int64_t n_out = 0, work = 0;
  if (!product_within({M, N}, in.limits().max_elements, &n_out)) return too_big("out [M, N]");
  if (!product_within({M, N, K}, in.limits().max_work, &work)) return too_big("gemm M*N*K");
  std::vector<float> o(static_cast<size_t>(n_out));
  ref::gemm_f32(as<float>(a), as<float>(b), has_bias ? as<float>(bias) : nullptr, M, K, N, o.data());
  out->add("out", DType::kF32, {M, N}, o.data(), o.size() * sizeof(float));
  return Status::Ok();
}

Status run_masked_attention(Inputs& in, SafetensorsWriter* out) {
  std::vector<int64_t> qs, ks, vs, ms, ts;
  std::vector<uint8_t> q, k, v, mask, tile;
  DTRT_RETURN_IF_ERROR(in.get("q", DType::kF32, 3, &qs, &q));
  DTRT_RETURN_IF_ERROR(in.get("k", DType::kF32, 3, &ks, &k));
  DTRT_RETURN_IF_ERROR(in.get("v", DType::kF32, 3, &vs, &v));
  DTRT_RETURN_IF_ERROR(in.get("mask", DType::kU8, 2, &ms, &mask));
  bool has_tile = false;
  DTRT_RETURN_IF_ERROR(in.get_optional("tile", DType::kI64, 1, &ts, &tile, &has_tile));
  int64_t tq = 64, tk = 64;
  if (has_tile) {
    if (ts[0] != 2) return bad("tile must be i64 [2]: query tile, key tile");
    tq = as<int64_t>(tile)[0], tk = as<int64_t>(tile)[1];
    if (tq < 1 || tk < 1 || tq > (1 << 20) || tk > (1 << 20)) return bad("tile sizes must be in [1, 2^20]");
  }
  const int64_t heads = qs[0], nq = qs[1], hd = qs[2], nk = ks[1];
  if (ks[0] != heads || ks[2] != hd) return bad("k must be [heads, Nk, hd] matching q");
  if (vs != ks) return bad("v must have the shape of k [heads, Nk, hd]");
  if (ms[0] != nq || ms[1] != nk) return bad("mask must be u8 [Nq, Nk]");
  if (nq > (1 << 24) || nk > (1 << 24)) return bad("Nq and Nk must be below 2^24");
  for (uint8_t m : mask)
    if (m > 1) return bad("mask values must be 0 (masked) or 1 (may attend)");
  const int64_t lim = in.limits().max_elements;
  int64_t n_out = 0, work = 0, n_tiles = 0;
  if (!product_within({heads, nq, hd}, lim, &n_out)) return too_big("out [heads, Nq, hd]");
  if (!product_within({heads, nq, nk, hd, 2}, in.limits().max_work, &work)) return too_big("masked_attention");
  // A tile longer than its axis is that axis: the same tiles, and scratch sized by the data.
  tq = tq < nq ? tq : nq, tk = tk < nk ? tk : nk;
  const int64_t n_qt = ref::tiles_for(nq, tq), n_kt = ref::tiles_for(nk, tk);
  if (!product_within({n_qt, n_kt}, lim, &n_tiles)) return too_big("the tile summary");
  const size_t n_scratch = ref::masked_attention_scratch_floats(tq, tk, hd);
  if (n_scratch > static_cast<size_t>(lim)) return too_big("the attention scratch (tile sizes times hd)");
  std::vector<int32_t> qstart(static_cast<size_t>(n_qt + 1)), kstart(static_cast<size_t>(n_kt + 1));
  ref::MaskTiles t;
  t.nq = nq, t.nk = nk;
  t.n_qt = ref::uniform_tile_starts(nq, tq, qstart.data());
  t.n_kt = ref::uniform_tile_starts(nk, tk, kstart.data());
  std::vector<uint8_t> summary(static_cast<size_t>(n_tiles));
  int64_t counts[3];
  ref::summarize_mask_tiles(mask.data(), nk, qstart.data(), t.n_qt, kstart.data(), t.n_kt, summary.data(), counts);
  t.q_start = qstart.data(), t.k_start = kstart.data(), t.summary = summary.data();
  t.mask = mask.data(), t.ld_mask = nk;
  std::vector<float> scratch(n_scratch);
  std::vector<float> o(static_cast<size_t>(n_out));
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  for (int64_t h = 0; h < heads; ++h)
    ref::masked_attention_tiled_f32(as<float>(q) + h * nq * hd, hd, as<float>(k) + h * nk * hd, hd,
                                    as<float>(v) + h * nk * hd, hd, hd, scale, t, 0, t.n_qt, scratch.data(),
                                    o.data() + h * nq * hd, hd);
  out->add("out", DType::kF32, {heads, nq, hd}, o.data(), o.size() * sizeof(float));
  out->add("tiles", DType::kI64, {3}, counts, sizeof counts);
  return Status::Ok();
}

}  // namespace

Status run_kernel_op(const std::string& op, const SafetensorsFile& in, const KernelOpLimits& limits,
                     SafetensorsWriter* out) {
  Inputs inputs(in, limits);
  try {
    if (op == "msda") return run_msda(inputs, out);
    if (op == "layernorm") return run_layernorm(inputs, out);
    if (op == "gemm") return run_gemm(inputs, out);
    if (op == "masked_attention") return run_masked_attention(inputs, out);
  } catch (const std::bad_alloc&) {
    return make_status(StatusCode::kInvalidArgument, "%s: out of memory for its buffers", op.c_str());
  }
  return make_status(StatusCode::kUnsupported, "unknown OP '%s'", op.c_str());
}

}  // namespace dtrt
