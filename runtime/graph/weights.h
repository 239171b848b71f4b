// The tokenizer's weights: one place that names every tensor the config needs, with its
// shape (docs/model.md). The same function both lists the weights (for the initialiser,
// dt-quant and the docs) and binds them to pointers into a model file (for the runtime),
// so the two cannot drift apart.
#pragma once
#include <cstdint>

#include "runtime/core/config.h"
#include "runtime/core/model_file.h"

namespace dtrt {

struct LinearW {
  const float* w = nullptr;  // [out, in] (convs: [out, in, kh, kw])
  const float* b = nullptr;  // [out]
};
struct NormW {
  const float* g = nullptr;  // [C]
  const float* b = nullptr;  // [C]
};
struct VitBlockW {
  NormW norm1, norm2;
  LinearW qkv, proj, fc1, fc2;
};
struct EncLayerW {
  LinearW sa_offsets, sa_weights, sa_value, sa_output;  // attentions.0
  LinearW ca_offsets, ca_weights, ca_value, ca_output;  // attentions.1
  NormW norms[3];
  LinearW ffn1, ffn2;
};

constexpr int kMaxVitDepth = 64;
constexpr int kMaxEncLayers = 32;

struct TokenizerWeights {
  LinearW patch_embed;            // [d, 3, 16, 16]
  const float* pos_embed = nullptr;  // [1, Np, d]
  VitBlockW blocks[kMaxVitDepth];
  LinearW lateral[3];             // [C, d, 1, 1]
  LinearW fpn[4];                 // [C, C, 3, 3]
  const float* bev_embedding = nullptr;  // [N, C]
  LinearW bev_pos_proj;           // [C, 4·pos_freqs]
  const float* cams_embeds = nullptr;    // [n_cams, C]
  const float* level_embeds = nullptr;   // [4, C]
  EncLayerW layers[kMaxEncLayers];
  LinearW patchify;               // [c_tok, C, p, p]
};

// Receives each weight in turn. bind() returns the tensor's data (or null when only
// listing); errors are kept by the binder and reported after the walk.
class WeightBinder {
 public:
  virtual const float* bind(const char* name, int ndim, const int64_t* shape) = 0;

 protected:
  ~WeightBinder() = default;
};

// Walks every weight of the tokenizer in a fixed order.
void bind_tokenizer_weights(const ModelConfig& cfg, WeightBinder* binder, TokenizerWeights* out);

// Binds from a parsed model file: every tensor must exist, be fp32 and have exactly the
// shape the config implies, and the file may hold no tensor the config does not use.
Status bind_from_model(const ModelFile& model, TokenizerWeights* out);

}  // namespace dtrt
