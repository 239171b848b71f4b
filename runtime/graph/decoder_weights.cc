#include "runtime/graph/decoder_weights.h"

#include <cstdio>

namespace dtrt {

namespace {

struct Walker {
  WeightBinder* b;
  char buf[kDtmNameBytes];

  const char* name(const char* fmt, unsigned i) {
    std::snprintf(buf, sizeof buf, fmt, i);
    return buf;
  }
  const float* t(const char* n, int64_t d0, int64_t d1 = 0, int64_t d2 = 0, int64_t d3 = 0) {
    const int64_t shape[4] = {d0, d1, d2, d3};
    const int ndim = d1 == 0 ? 1 : d2 == 0 ? 2 : d3 == 0 ? 3 : 4;
    return b->bind(n, ndim, shape);
  }
  LinearW lin(const char* prefix, int64_t out, int64_t in, int64_t kh = 0, int64_t kw = 0) {
    char p[kDtmNameBytes - 8], n[kDtmNameBytes];
    std::snprintf(p, sizeof p, "%s", prefix);
    LinearW l;
    std::snprintf(n, sizeof n, "%s.weight", p);
    l.w = t(n, out, in, kh, kw);
    std::snprintf(n, sizeof n, "%s.bias", p);
    l.b = t(n, out);
    return l;
  }
  NormW norm(const char* prefix, int64_t c) {
    const LinearW l = lin(prefix, c, 0);
    NormW nw;
    nw.g = l.w;
    nw.b = l.b;
    return nw;
  }
};

// Counts the decoder tensors present (by name and shape) without touching their data.
class Counter final : public WeightBinder {
 public:
  explicit Counter(const ModelFile& m) : model_(m) {}
  const float* bind(const char* name, int ndim, const int64_t* shape) override {
    ++wanted_;
    const DtmTensor* t = model_.find(name);
    if (t == nullptr) {
      if (missing_ == 0) std::snprintf(first_missing_, sizeof first_missing_, "%s", name);
      ++missing_;
      return nullptr;
    }
    ++present_;
    bool same = static_cast<int>(t->ndim) == ndim;
    for (int i = 0; same && i < ndim; ++i) same = t->shape[i] == static_cast<uint64_t>(shape[i]);
    if (!same && bad_shape_[0] == '\0') std::snprintf(bad_shape_, sizeof bad_shape_, "%s", name);
    return nullptr;
  }
  Status finish(uint32_t* n) const {
    *n = 0;
    if (present_ == 0) return Status::Ok();
    if (missing_ > 0)
      return make_status(StatusCode::kMissingTensor,
                         "model file has %u of the %u decoder tensors; no tensor '%s' (a file holds all or none)",
                         present_, wanted_, first_missing_);
    if (bad_shape_[0] != '\0')
      return make_status(StatusCode::kShapeMismatch, "decoder tensor '%s' does not have the shape the config (%s) needs",
                         bad_shape_, model_.config.preset);
    *n = present_;
    return Status::Ok();
  }

 private:
  const ModelFile& model_;
  uint32_t wanted_ = 0, present_ = 0, missing_ = 0;
  char first_missing_[kDtmNameBytes] = {0};
  char bad_shape_[kDtmNameBytes] = {0};
};

// Binds fp32 tensors with exact shapes; keeps the first error.
class Binder final : public WeightBinder {
 public:
  explicit Binder(const ModelFile& m) : model_(m) {}
  const float* bind(const char* name, int ndim, const int64_t* shape) override {
    if (!status_.ok()) return nullptr;
    const DtmTensor* t = model_.find(name);
    if (t == nullptr) {
      status_ = make_status(StatusCode::kMissingTensor,
                            "model file has no tensor '%s': full mode needs the decoder and head weights", name);
      return nullptr;
    }
    if (t->dtype != static_cast<uint32_t>(DType::kF32)) {
      status_ = make_status(StatusCode::kUnsupported, "decoder tensor '%s' is %s; the decoder reads f32 only", name,
                            dtype_traits(static_cast<DType>(t->dtype)).name);
      return nullptr;
    }
    bool same = static_cast<int>(t->ndim) == ndim;
    for (int i = 0; same && i < ndim; ++i) same = t->shape[i] == static_cast<uint64_t>(shape[i]);
    if (!same) {
      status_ = make_status(StatusCode::kShapeMismatch, "decoder tensor '%s' does not have the shape the config (%s) needs",
                            name, model_.config.preset);
      return nullptr;
    }
    return static_cast<const float*>(model_.payload(*t));
  }
  const Status& status() const { return status_; }

 private:
  const ModelFile& model_;
  Status status_;
};

void view_head(Walker& k, const char* name, int64_t ch, int64_t D, ViewHeadW* h) {
  char p[64];
  std::snprintf(p, sizeof p, "heads.%s.proj", name);
  h->proj = k.lin(p, 256 * ch, D);
  std::snprintf(p, sizeof p, "heads.%s.refine", name);
  h->refine = k.lin(p, ch, ch, 3, 3);
}

}  // namespace

void bind_decoder_weights(const ModelConfig& c, WeightBinder* binder, DecoderWeights* w) {
  if (c.dec_blocks == 0) return;
  Walker k{binder, {0}};
  const int64_t D = c.dec_dim, R = kRayHidden, Co = kOccChannels, p = c.tok_patch;
  w->cls_token = k.t("decoder.cls_token", 1, 1, D);
  w->scene_pos_embed = k.t("decoder.scene_pos_embed", 1, kTokGrid * kTokGrid, D);
  w->mask_token = k.t("decoder.mask_token", 1, 1, D);
  w->view_pos_embed = k.t("decoder.view_pos_embed", 1, cfg_np(c), D);
  w->cams_embeds = k.t("decoder.cams_embeds", c.n_cams, D);
  w->ray_fc1 = k.lin("decoder.ray_mlp.fc1", R, 6);
  w->ray_fc2 = k.lin("decoder.ray_mlp.fc2", R, R);
  w->ray_proj = k.lin("decoder.ray_proj", D, R);
  for (unsigned i = 0; i < c.dec_blocks && i < kMaxDecBlocks; ++i) {
    VitBlockW& b = w->blocks[i];
    b.norm1 = k.norm(k.name("decoder.blocks.%u.norm1", i), D);
    b.qkv = k.lin(k.name("decoder.blocks.%u.attn.qkv", i), 3 * D, D);
    b.proj = k.lin(k.name("decoder.blocks.%u.attn.proj", i), D, D);
    b.norm2 = k.norm(k.name("decoder.blocks.%u.norm2", i), D);
    b.fc1 = k.lin(k.name("decoder.blocks.%u.mlp.fc1", i), 4 * D, D);
    b.fc2 = k.lin(k.name("decoder.blocks.%u.mlp.fc2", i), D, 4 * D);
  }
  w->norm = k.norm("decoder.norm", D);
  w->occ_norm = k.norm("heads.occ.norm", D);
  w->occ_proj = k.lin("heads.occ.proj", p * p * Co, D);
  w->occ_dw = k.lin("heads.occ.dw", Co, 1, 3, 3);
  w->occ_pw = k.lin("heads.occ.pw", Co, Co, 1, 1);
  w->occ_film_scale = k.t("heads.occ.film.scale", 8, Co);
  w->occ_film_shift = k.t("heads.occ.film.shift", 8, Co);
  w->occ_cls = k.lin("heads.occ.cls", kOccClasses, Co);
  view_head(k, "rgb", 3, D, &w->rgb);
  view_head(k, "depth", 1, D, &w->depth);
  w->depth_affine = k.lin("heads.depth.affine", 2, D);
  view_head(k, "sem", kSemClasses, D, &w->sem);
}

Status count_decoder_tensors(const ModelFile& model, uint32_t* n) {
  *n = 0;
  if (model.config.dec_blocks > kMaxDecBlocks) return Status::Ok();  // cannot be walked; bind reports it
  Counter counter(model);
  DecoderWeights unused;  // pointers only, a few KB of stack; the counter binds nothing
  bind_decoder_weights(model.config, &counter, &unused);
  return counter.finish(n);
}

Status bind_decoder_from_model(const ModelFile& model, DecoderWeights* out) {
  if (model.config.dec_blocks == 0)
    return make_status(StatusCode::kUnsupported, "the model config has no decoder (dec_blocks = 0): full mode needs one");
  if (model.config.dec_blocks > kMaxDecBlocks)
    return make_status(StatusCode::kUnsupported, "dec_blocks %u, this build supports at most %d", model.config.dec_blocks,
                       kMaxDecBlocks);
  Binder binder(model);
  bind_decoder_weights(model.config, &binder, out);
  return binder.status();
}

}  // namespace dtrt
