// The decoder's and heads' weights (docs/model.md §6, §7): one walk that names every
// tensor with its shape, used to list them (seeded init, dt-quant, docs) and to bind them
// to a model file (the runtime), like bind_tokenizer_weights for the encoder.
#pragma once
#include <cstdint>

#include "runtime/core/config.h"
#include "runtime/core/model_file.h"
#include "runtime/graph/weights.h"

namespace dtrt {

constexpr int kMaxDecBlocks = 32;
constexpr uint32_t kRayHidden = 64;    // width of the Plücker-ray MLP
constexpr uint32_t kOccChannels = 64;  // Co: channels of the occupancy plane
constexpr uint32_t kOccClasses = 18;   // 17 semantic classes + empty
constexpr uint32_t kSemClasses = 17;
constexpr uint32_t kOccX = 200, kOccY = 200, kOccZ = 16;  // occupancy output grid

struct ViewHeadW {
  LinearW proj;    // [256·Ch, D]: per-patch unpatchify
  LinearW refine;  // [Ch, Ch, 3, 3]
};

struct DecoderWeights {
  const float* cls_token = nullptr;        // [1, 1, D]
  const float* scene_pos_embed = nullptr;  // [1, 1024, D]
  const float* mask_token = nullptr;       // [1, 1, D]
  const float* view_pos_embed = nullptr;   // [1, Np, D]
  const float* cams_embeds = nullptr;      // [n_cams, D]
  LinearW ray_fc1, ray_fc2, ray_proj;      // [R, 6], [R, R], [D, R]
  VitBlockW blocks[kMaxDecBlocks];         // qkv [3D, D], proj [D, D], fc1 [4D, D], fc2 [D, 4D]
  NormW norm;                              // [D]
  // Heads.
  NormW occ_norm;                    // [D]
  LinearW occ_proj;                  // [p·p·Co, D]
  LinearW occ_dw;                    // [Co, 1, 3, 3] depthwise
  LinearW occ_pw;                    // [Co, Co, 1, 1]
  const float* occ_film_scale = nullptr;  // [8, Co]
  const float* occ_film_shift = nullptr;  // [8, Co]
  LinearW occ_cls;                   // [18, Co]
  ViewHeadW rgb, depth, sem;         // Ch = 3, 1, 17
  LinearW depth_affine;              // [2, D]
};

// Walks every decoder and head weight in a fixed order (after the tokenizer's in a file).
// Does nothing when cfg.dec_blocks == 0 (a model without a decoder).
void bind_decoder_weights(const ModelConfig& cfg, WeightBinder* binder, DecoderWeights* out);

// How many of the decoder's tensors a model file holds, for bind_from_model's "no unknown
// tensor" rule: 0 (a tokenizer-only file) or all of them, each with exactly its shape.
// A partial set is kMissingTensor naming the first one missing; a wrong shape is
// kShapeMismatch. The dtype is not checked here (full mode checks it when it binds).
Status count_decoder_tensors(const ModelFile& model, uint32_t* n);

// Binds every decoder tensor (all must be present, fp32, with exactly their shapes).
Status bind_decoder_from_model(const ModelFile& model, DecoderWeights* out);

}  // namespace dtrt
