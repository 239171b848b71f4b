// The model configuration: every size the graph, the planner and the weight table
// derive from. Stored verbatim in the .dtm file (docs/formats.md); the numbers of the
// presets are those of docs/model.md.
#pragma once
#include <cstdint>

#include "runtime/core/status.h"

namespace dtrt {

// Plain old data, fixed layout: it is written into model files as bytes.
struct ModelConfig {
  char preset[16];        // "tiny", "ecu", "paper" or a custom name
  uint32_t n_cams;        // cameras in the rig the model expects
  uint32_t img_h, img_w;  // model input size, pixels
  uint32_t vit_patch;     // 16
  uint32_t vit_dim, vit_depth, vit_heads, vit_mlp;
  uint32_t vit_out_idx[3];  // blocks whose outputs feed the FPN
  // image encoder
  uint32_t vit_kind;        // VitKind: kDinov3 (RoPE, CLS + registers, LayerScale) or kLearnedPos (timm)
  uint32_t vit_registers;   // register tokens between CLS and the patch tokens (DINOv3: 4)
  float vit_rope_theta;     // RoPE base period (DINOv3: 100); 0 for kLearnedPos
  float vit_ln_eps;         // epsilon of the encoder's LayerNorms (DINOv3: 1e-5, timm: 1e-6)
  uint32_t c_bev;           // FPN / BEV channels
  uint32_t bev_h, bev_w;    // BEV grid cells
  uint32_t enc_layers;
  uint32_t ffn_dim;
  uint32_t tok_patch, c_tok;  // patchify: p×p cells → one c_tok token
  uint32_t sa_heads, sa_points;
  uint32_t ca_heads, ca_levels, ca_points, z_anchors;
  uint32_t pos_freqs;  // Fourier frequencies per axis of the BEV positional encoding
  uint32_t dec_blocks, dec_dim, dec_heads;  // decoder (full mode)
  // heads (full mode; docs/model.md §7). Zero when dec_blocks is 0.
  uint32_t head_levels[4];  // ViewTokenDecoder pyramid widths at strides 16, 32, 64, 128 (level 0: the projection)
  uint32_t head_fuse;       // width of its DPT fusion blocks
  uint32_t head_up[3];      // widths of its three ×2 upsampling stages (strides 4, 2, 1)
  uint32_t occ_dim;         // OccAdaptor plane channels (at bev_h × bev_w)
  uint32_t occ_up;          // OccHead transposed-conv stages (kernel 2, stride 2: ×2 each)
  uint32_t occ_vol_dim;     // channels of the 3D volume (FiLM, refinement, classifier)
  uint32_t occ_refine;      // 3D refinement blocks (0: none)
  uint32_t occ_grid[3];     // occupancy output voxels along x, y, z
  float occ_range[6];       // its extent, metres: x0, y0, z0, x1, y1, z1 (voxel = extent / grid)
  uint32_t reserved[6];  // zero; room for later fields
  float pc_range[6];  // metres: x0, y0, z0, x1, y1, z1
};
static_assert(sizeof(ModelConfig) == 276, "ModelConfig is part of the file format");

// The image encoder (docs/model.md §1). Both run the same pre-norm block with a final
// LayerNorm on the three tapped outputs; they differ in how tokens learn their position.
enum class VitKind : uint32_t {
  kDinov3 = 0,      // DINOv3: [CLS, registers, patches], 2D RoPE on the patch tokens, LayerScale on both
                    // residual branches, no key bias (the presets)
  kLearnedPos = 1,  // timm ViT: [CLS, patches] + a learned position table, no LayerScale (a variant
                    // for timm checkpoints, docs/weights.md)
};
constexpr uint32_t kMaxRegisters = 16;

constexpr uint32_t kTokGrid = 32;  // scene tokens are always 32×32
constexpr uint32_t kFpnLevels = 4;
constexpr uint32_t kMaxCams = 8;
constexpr uint32_t kMaxOccUp = 3;  // transposed-conv stages of the occupancy head

// Fills `out` with a named preset; returns false for an unknown name.
bool preset_config(const char* name, ModelConfig* out);

// Checks that every field is in range and that the sizes fit together
// (patch grid, head dims, 32×32 tokens, ...). The message names the bad field.
Status validate_config(const ModelConfig& cfg);
// The heads block alone (validate_config calls it when dec_blocks > 0).
Status validate_heads(const ModelConfig& cfg);

// Derived sizes.
inline uint32_t cfg_hp(const ModelConfig& c) { return c.img_h / c.vit_patch; }
inline uint32_t cfg_wp(const ModelConfig& c) { return c.img_w / c.vit_patch; }
inline uint32_t cfg_np(const ModelConfig& c) { return cfg_hp(c) * cfg_wp(c); }
inline bool cfg_dinov3(const ModelConfig& c) { return c.vit_kind == static_cast<uint32_t>(VitKind::kDinov3); }
// Tokens before the patch tokens (CLS and registers), and all tokens, per camera.
inline uint32_t cfg_vit_prefix(const ModelConfig& c) { return 1 + c.vit_registers; }
inline uint32_t cfg_vit_tokens(const ModelConfig& c) { return cfg_vit_prefix(c) + cfg_np(c); }
inline uint32_t cfg_bev_cells(const ModelConfig& c) { return c.bev_h * c.bev_w; }
// FPN level sizes (docs/model.md §2): stride 8, 16, 32, 64.
void fpn_level_shape(const ModelConfig& c, uint32_t level, uint32_t* h, uint32_t* w);
// Channels after occupancy transposed-conv stage i (i = 0: the OccAdaptor's occ_dim; the
// last, i = occ_up: occ_vol_dim; in between occ_dim halved per stage).
inline uint32_t cfg_occ_channels(const ModelConfig& c, uint32_t i) {
  return i == c.occ_up ? c.occ_vol_dim : c.occ_dim >> i;
}

}  // namespace dtrt
