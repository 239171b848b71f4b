// Model presets and config validation (runtime/core/config.h) and the JSON form of the
// config (host/config_json.h), against the numbers of docs/model.md's preset table.
#include "runtime/core/config.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "host/config_json.h"

namespace dtrt {
namespace {

ModelConfig preset(const char* name) {
  ModelConfig c;
  std::memset(&c, 0x77, sizeof c);
  EXPECT_TRUE(preset_config(name, &c)) << name;
  return c;
}

// One row of docs/model.md's table.
struct Row {
  const char* name;
  uint32_t img_h, img_w, d, depth, heads, out0, out1, out2, C, bev, enc, p, c_tok;
  uint32_t dec_blocks, dec_dim, dec_heads;  // docs/model.md, presets
};
const Row kRows[] = {
    {"tiny", 64, 176, 64, 4, 2, 0, 1, 3, 64, 64, 1, 2, 128, 2, 128, 4},
    {"ecu", 256, 704, 384, 12, 6, 3, 7, 11, 256, 128, 3, 4, 384, 4, 384, 6},
    {"paper", 256, 704, 768, 12, 12, 3, 7, 11, 256, 128, 6, 4, 768, 12, 768, 12},
};

TEST(Config, PresetsHaveTheDocumentedNumbers) {
  for (const Row& r : kRows) {
    SCOPED_TRACE(r.name);
    const ModelConfig c = preset(r.name);
    EXPECT_STREQ(c.preset, r.name);
    EXPECT_EQ(c.n_cams, 6u);
    EXPECT_EQ(c.img_h, r.img_h);
    EXPECT_EQ(c.img_w, r.img_w);
    EXPECT_EQ(c.vit_patch, 16u);
    EXPECT_EQ(c.vit_dim, r.d);
    EXPECT_EQ(c.vit_depth, r.depth);
    EXPECT_EQ(c.vit_heads, r.heads);
    EXPECT_EQ(c.vit_mlp, 4 * r.d);
    EXPECT_EQ(c.vit_out_idx[0], r.out0);
    EXPECT_EQ(c.vit_out_idx[1], r.out1);
    EXPECT_EQ(c.vit_out_idx[2], r.out2);
    EXPECT_EQ(c.c_bev, r.C);
    EXPECT_EQ(c.bev_h, r.bev);
    EXPECT_EQ(c.bev_w, r.bev);
    EXPECT_EQ(c.enc_layers, r.enc);
    EXPECT_EQ(c.ffn_dim, 2 * r.C);
    EXPECT_EQ(c.tok_patch, r.p);
    EXPECT_EQ(c.c_tok, r.c_tok);
    EXPECT_EQ(c.bev_h, kTokGrid * c.tok_patch) << "scene tokens must be 32x32";
    EXPECT_EQ(c.sa_heads, 8u);
    EXPECT_EQ(c.sa_points, 4u);
    EXPECT_EQ(c.ca_heads, 8u);
    EXPECT_EQ(c.ca_levels, 4u);
    EXPECT_EQ(c.ca_points, 8u);
    EXPECT_EQ(c.z_anchors, 4u);
    EXPECT_EQ(c.pos_freqs, 8u);
    EXPECT_EQ(c.dec_blocks, r.dec_blocks);
    EXPECT_EQ(c.dec_dim, r.dec_dim);
    EXPECT_EQ(c.dec_heads, r.dec_heads);
    const float pc[6] = {-51.2f, -51.2f, -5.0f, 51.2f, 51.2f, 3.0f};
    for (int i = 0; i < 6; ++i) EXPECT_EQ(c.pc_range[i], pc[i]) << "pc_range[" << i << "]";
    for (uint32_t v : c.reserved) EXPECT_EQ(v, 0u);
    // The rest of the preset name is zero (the config is written to files byte by byte).
    for (size_t i = std::strlen(c.preset); i < sizeof c.preset; ++i) EXPECT_EQ(c.preset[i], 0) << i;
    // vit_out_idx = [depth/3 - 1, 2 depth/3 - 1, depth - 1].
    EXPECT_EQ(c.vit_out_idx[0], c.vit_depth / 3 - 1);
    EXPECT_EQ(c.vit_out_idx[1], 2 * c.vit_depth / 3 - 1);
    EXPECT_EQ(c.vit_out_idx[2], c.vit_depth - 1);
    Status st = validate_config(c);
    EXPECT_TRUE(st.ok()) << st.message;
  }
}

// The heads block (docs/model.md §7): the paper's DPT widths and occupancy head, ecu at
// half width without 3D convs, tiny small without them; SurroundOcc's grid (tiny: its extent
// in 1 m voxels).
TEST(Config, PresetHeadsHaveTheDocumentedNumbers) {
  struct Heads {
    const char* name;
    uint32_t levels[4], fuse, up[3], occ_dim, occ_up, occ_vol, refine;
  };
  const Heads want[] = {
      {"tiny", {32, 64, 128, 128}, 32, {16, 8, 8}, 32, 1, 8, 0},
      {"ecu", {128, 256, 512, 512}, 128, {64, 32, 16}, 128, 1, 32, 0},
      {"paper", {256, 512, 1024, 1024}, 256, {128, 64, 32}, 256, 1, 64, 1},
  };
  for (const Heads& h : want) {
    SCOPED_TRACE(h.name);
    const ModelConfig c = preset(h.name);
    for (int l = 0; l < 4; ++l) EXPECT_EQ(c.head_levels[l], h.levels[l]) << l;
    EXPECT_EQ(c.head_fuse, h.fuse);
    for (int j = 0; j < 3; ++j) EXPECT_EQ(c.head_up[j], h.up[j]) << j;
    EXPECT_EQ(c.occ_dim, h.occ_dim);
    EXPECT_EQ(c.occ_up, h.occ_up);
    EXPECT_EQ(c.occ_vol_dim, h.occ_vol);
    EXPECT_EQ(c.occ_refine, h.refine);
    EXPECT_EQ(cfg_occ_channels(c, 0), h.occ_dim);
    EXPECT_EQ(cfg_occ_channels(c, c.occ_up), h.occ_vol);
    // SurroundOcc's occupancy extent, ±50 m and z −5 … 3 m, in its 0.5 m voxels (tiny: 1 m,
    // each voxel exactly 2 × 2 × 2 of SurroundOcc's).
    const float voxel = std::strcmp(h.name, "tiny") == 0 ? 1.0f : 0.5f;
    const uint32_t n = voxel == 0.5f ? 2 : 1;
    const uint32_t grid[3] = {100 * n, 100 * n, 8 * n};
    const float range[6] = {-50.0f, -50.0f, -5.0f, 50.0f, 50.0f, 3.0f};
    for (int i = 0; i < 3; ++i) EXPECT_EQ(c.occ_grid[i], grid[i]) << i;
    for (int i = 0; i < 6; ++i) EXPECT_EQ(c.occ_range[i], range[i]) << i;
    for (int i = 0; i < 3; ++i) EXPECT_EQ((c.occ_range[i + 3] - c.occ_range[i]) / static_cast<float>(c.occ_grid[i]), voxel);
  }
}

TEST(Config, UnknownPreset) {
  ModelConfig c;
  EXPECT_FALSE(preset_config("huge", &c));
  EXPECT_FALSE(preset_config("", &c));
  EXPECT_FALSE(preset_config("Tiny", &c));
}

TEST(Config, PatchGridAndFpnLevelShapes) {
  struct Want {
    const char* name;
    uint32_t hp, wp;
    uint32_t h[4], w[4];
  };
  const Want wants[] = {
      {"tiny", 4, 11, {8, 4, 2, 1}, {22, 11, 5, 3}},
      {"ecu", 16, 44, {32, 16, 8, 4}, {88, 44, 22, 11}},
      {"paper", 16, 44, {32, 16, 8, 4}, {88, 44, 22, 11}},
  };
  for (const Want& want : wants) {
    SCOPED_TRACE(want.name);
    const ModelConfig c = preset(want.name);
    EXPECT_EQ(cfg_hp(c), want.hp);
    EXPECT_EQ(cfg_wp(c), want.wp);
    EXPECT_EQ(cfg_np(c), want.hp * want.wp);
    EXPECT_EQ(cfg_bev_cells(c), c.bev_h * c.bev_w);
    for (uint32_t l = 0; l < 4; ++l) {
      uint32_t h = 0, w = 0;
      fpn_level_shape(c, l, &h, &w);
      EXPECT_EQ(h, want.h[l]) << "level " << l;
      EXPECT_EQ(w, want.w[l]) << "level " << l;
    }
  }
  // Level 3 is a 3x3 stride-2 pad-1 conv of level 2: floor((H-1)/2)+1, also for odd sizes.
  ModelConfig c = preset("tiny");
  c.img_h = 80, c.img_w = 208;  // 5 x 13 patches: level 2 is 2 x 6, level 3 is 1 x 3
  uint32_t h, w;
  fpn_level_shape(c, 2, &h, &w);
  EXPECT_EQ(h, 2u);
  EXPECT_EQ(w, 6u);
  fpn_level_shape(c, 3, &h, &w);
  EXPECT_EQ(h, 1u);
  EXPECT_EQ(w, 3u);
}

TEST(Config, JsonRoundTripIsExact) {
  for (const char* name : {"tiny", "ecu", "paper"}) {
    const ModelConfig c = preset(name);
    const std::string json = config_to_json(c);
    ModelConfig back;
    std::memset(&back, 0x55, sizeof back);
    Status st = config_from_json(json, &back);
    ASSERT_TRUE(st.ok()) << name << ": " << st.message << "\n" << json;
    EXPECT_EQ(std::memcmp(&back, &c, sizeof c), 0) << name << ": " << json;
  }
  // A custom config with floats that have no short decimal form.
  ModelConfig c = preset("tiny");
  std::memset(c.preset, 0, sizeof c.preset);
  std::strcpy(c.preset, "custom-15chars!");
  const float pc[6] = {-50.1f, -49.7f, -4.3f, 1.0f / 3.0f, 50.3f, 2.9f};
  std::memcpy(c.pc_range, pc, sizeof pc);
  c.pc_range[3] = std::nextafter(51.2f, 100.0f);
  ASSERT_TRUE(validate_config(c).ok());
  ModelConfig back;
  Status st = config_from_json(config_to_json(c), &back);
  ASSERT_TRUE(st.ok()) << st.message;
  EXPECT_EQ(std::memcmp(&back, &c, sizeof c), 0) << config_to_json(c);
}

TEST(Config, JsonRejectsInvalidConfigsAndMissingFields) {
  ModelConfig c = preset("tiny");
  c.n_cams = 9;
  ModelConfig out = preset("ecu");
  const ModelConfig before = out;
  Status st = config_from_json(config_to_json(c), &out);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(std::string(st.message).find("n_cams"), std::string::npos) << st.message;
  EXPECT_EQ(std::memcmp(&out, &before, sizeof out), 0) << "output written on error";
  // Drop one field.
  std::string json = config_to_json(preset("tiny"));
  const size_t at = json.find(", \"c_tok\": 128");
  ASSERT_NE(at, std::string::npos) << json;
  json.erase(at, std::strlen(", \"c_tok\": 128"));
  st = config_from_json(json, &out);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(std::string(st.message).find("c_tok"), std::string::npos) << st.message;
}

::testing::AssertionResult rejects(const ModelConfig& c, const char* field) {
  Status st = validate_config(c);
  if (st.ok()) return ::testing::AssertionFailure() << "validated, expected an error naming " << field;
  if (std::string(st.message).find(field) == std::string::npos)
    return ::testing::AssertionFailure() << "message \"" << st.message << "\" does not name " << field;
  return ::testing::AssertionSuccess();
}

TEST(Config, ValidateRejectsWithTheFieldNamed) {
  ModelConfig c = preset("tiny");
  c.vit_heads = 3;  // 64 % 3 != 0
  EXPECT_TRUE(rejects(c, "vit_heads"));

  c = preset("tiny");
  c.img_h = 72;  // not a multiple of 16
  EXPECT_TRUE(rejects(c, "img_h"));

  c = preset("tiny");
  c.img_w = 180;
  EXPECT_TRUE(rejects(c, "img_w"));

  c = preset("tiny");
  c.tok_patch = 4;  // bev 64 would need p = 2 for 32x32 tokens
  EXPECT_TRUE(rejects(c, "tok_patch"));
  EXPECT_TRUE(rejects(c, "bev"));

  c = preset("tiny");
  c.bev_w = 32;  // not square
  EXPECT_TRUE(rejects(c, "bev"));

  c = preset("tiny");
  c.ca_points = 6;  // not a multiple of z_anchors 4
  EXPECT_TRUE(rejects(c, "ca_points"));

  c = preset("tiny");
  c.vit_out_idx[2] = 4;  // == depth
  EXPECT_TRUE(rejects(c, "vit_out_idx"));
  c = preset("ecu");
  c.vit_out_idx[0] = 12;
  EXPECT_TRUE(rejects(c, "vit_out_idx"));

  for (int i = 0; i < 6; ++i) {
    c = preset("tiny");
    c.pc_range[i] = std::numeric_limits<float>::quiet_NaN();
    EXPECT_TRUE(rejects(c, "pc_range")) << i;
  }
  c = preset("tiny");
  c.pc_range[3] = std::numeric_limits<float>::infinity();
  EXPECT_TRUE(rejects(c, "pc_range"));
  c = preset("tiny");
  c.pc_range[5] = c.pc_range[2];  // empty z range
  EXPECT_TRUE(rejects(c, "pc_range"));

  c = preset("tiny");
  c.n_cams = 9;
  EXPECT_TRUE(rejects(c, "n_cams"));
  c.n_cams = 0;
  EXPECT_TRUE(rejects(c, "n_cams"));
  c.n_cams = 8;
  EXPECT_TRUE(validate_config(c).ok()) << "8 cameras is the maximum, not past it";

  c = preset("tiny");
  c.ca_levels = 3;
  EXPECT_TRUE(rejects(c, "ca_levels"));

  c = preset("tiny");
  c.ca_heads = 7;  // 64 % 7 != 0
  EXPECT_TRUE(rejects(c, "ca_heads"));

  c = preset("tiny");
  c.vit_patch = 14;
  EXPECT_TRUE(rejects(c, "vit_patch"));

  c = preset("tiny");
  std::memset(c.preset, 'x', sizeof c.preset);
  EXPECT_TRUE(rejects(c, "preset"));
}

// Every range check of validate_config / validate_heads, each side of each range, with the
// exact message (the part after "bad model file: "): a malformed model file is rejected for
// the right reason and names the field and its value. One field changed per row, on the
// tiny preset (a dinov3 encoder with a decoder, so the heads block is checked too).
struct BadField {
  const char* message;
  void (*mutate)(ModelConfig*);
};
const BadField kBadFields[] = {
    {"config: img_h 16 must be a multiple of 16 in [32, 4096]", [](ModelConfig* c) { c->img_h = 16; }},
    {"config: img_h 4112 must be a multiple of 16 in [32, 4096]", [](ModelConfig* c) { c->img_h = 4112; }},
    {"config: img_w 16 must be a multiple of 16 in [32, 4096]", [](ModelConfig* c) { c->img_w = 16; }},
    {"config: img_w 4112 must be a multiple of 16 in [32, 4096]", [](ModelConfig* c) { c->img_w = 4112; }},
    {"config: vit_dim 0 out of range", [](ModelConfig* c) { c->vit_dim = 0; }},
    {"config: vit_dim 4098 out of range", [](ModelConfig* c) { c->vit_dim = 4098; }},
    {"config: vit_dim 64 not divisible by vit_heads 0", [](ModelConfig* c) { c->vit_heads = 0; }},
    {"config: vit_depth 0 out of range", [](ModelConfig* c) { c->vit_depth = 0; }},
    {"config: vit_depth 65 out of range", [](ModelConfig* c) { c->vit_depth = 65; }},
    {"config: vit_mlp 0 out of range", [](ModelConfig* c) { c->vit_mlp = 0; }},
    {"config: vit_mlp 16385 out of range", [](ModelConfig* c) { c->vit_mlp = 16385; }},
    {"config: vit_kind 2 unknown (0 dinov3, 1 learned position table)", [](ModelConfig* c) { c->vit_kind = 2; }},
    {"config: vit_ln_eps must be in (0, 0.01)", [](ModelConfig* c) { c->vit_ln_eps = std::nanf(""); }},
    {"config: vit_ln_eps must be in (0, 0.01)", [](ModelConfig* c) { c->vit_ln_eps = 0.0f; }},
    {"config: vit_ln_eps must be in (0, 0.01)", [](ModelConfig* c) { c->vit_ln_eps = 0.01f; }},
    {"config: vit_registers 17 above 16", [](ModelConfig* c) { c->vit_registers = 17; }},
    {"config: vit head dim 34 must be a multiple of 4 for 2D RoPE", [](ModelConfig* c) { c->vit_dim = 68; }},
    {"config: vit_rope_theta must be in (1, 1e9)", [](ModelConfig* c) { c->vit_rope_theta = std::nanf(""); }},
    {"config: vit_rope_theta must be in (1, 1e9)", [](ModelConfig* c) { c->vit_rope_theta = 1.0f; }},
    {"config: vit_rope_theta must be in (1, 1e9)", [](ModelConfig* c) { c->vit_rope_theta = 1e9f; }},
    {"config: vit_registers 4: the learned-position encoder has none",
     [](ModelConfig* c) { c->vit_kind = static_cast<uint32_t>(VitKind::kLearnedPos); }},
    {"config: vit_rope_theta must be 0 for the learned-position encoder",
     [](ModelConfig* c) { c->vit_kind = static_cast<uint32_t>(VitKind::kLearnedPos), c->vit_registers = 0; }},
    {"config: vit_out_idx[0] = 4 not below depth 4", [](ModelConfig* c) { c->vit_out_idx[0] = 4; }},
    {"config: vit_out_idx[1] = 9 not below depth 4", [](ModelConfig* c) { c->vit_out_idx[1] = 9; }},
    {"config: c_bev 4 out of range", [](ModelConfig* c) { c->c_bev = 4; }},
    {"config: c_bev 4104 out of range", [](ModelConfig* c) { c->c_bev = 4104; }},
    {"config: c_bev 64 not divisible by ca_heads 0", [](ModelConfig* c) { c->ca_heads = 0; }},
    {"config: c_bev 64 not divisible by sa_heads 0", [](ModelConfig* c) { c->sa_heads = 0; }},
    {"config: c_bev 64 not divisible by sa_heads 7", [](ModelConfig* c) { c->sa_heads = 7; }},
    {"config: sa_points 0 out of range", [](ModelConfig* c) { c->sa_points = 0; }},
    {"config: sa_points 65 out of range", [](ModelConfig* c) { c->sa_points = 65; }},
    {"config: z_anchors 0 out of range", [](ModelConfig* c) { c->z_anchors = 0; }},
    {"config: z_anchors 17 out of range", [](ModelConfig* c) { c->z_anchors = 17; }},
    {"config: ca_points 0 must be a multiple of z_anchors 4", [](ModelConfig* c) { c->ca_points = 0; }},
    {"config: ca_points 68 must be a multiple of z_anchors 4", [](ModelConfig* c) { c->ca_points = 68; }},
    {"config: pos_freqs 0 out of range", [](ModelConfig* c) { c->pos_freqs = 0; }},
    {"config: pos_freqs 17 out of range", [](ModelConfig* c) { c->pos_freqs = 17; }},
    {"config: enc_layers 0 out of range", [](ModelConfig* c) { c->enc_layers = 0; }},
    {"config: enc_layers 33 out of range", [](ModelConfig* c) { c->enc_layers = 33; }},
    {"config: ffn_dim 0 out of range", [](ModelConfig* c) { c->ffn_dim = 0; }},
    {"config: ffn_dim 16385 out of range", [](ModelConfig* c) { c->ffn_dim = 16385; }},
    {"config: bev 0x0 must be 32*tok_patch (0) square", [](ModelConfig* c) { c->tok_patch = 0, c->bev_h = c->bev_w = 0; }},
    {"config: bev 544x544 must be 32*tok_patch (17) square",
     [](ModelConfig* c) { c->tok_patch = 17, c->bev_h = c->bev_w = 544; }},
    {"config: bev 64x32 must be 32*tok_patch (2) square", [](ModelConfig* c) { c->bev_w = 32; }},
    {"config: bev 32x64 must be 32*tok_patch (2) square", [](ModelConfig* c) { c->bev_h = 32; }},
    {"config: c_tok 0 out of range", [](ModelConfig* c) { c->c_tok = 0; }},
    {"config: c_tok 4097 out of range", [](ModelConfig* c) { c->c_tok = 4097; }},
    {"config: reserved[0] is 1, must be 0", [](ModelConfig* c) { c->reserved[0] = 1; }},
    {"config: reserved[5] is 7, must be 0", [](ModelConfig* c) { c->reserved[5] = 7; }},
    {"config: pc_range is empty", [](ModelConfig* c) { c->pc_range[3] = c->pc_range[0]; }},
    {"config: pc_range is empty", [](ModelConfig* c) { c->pc_range[4] = c->pc_range[1] - 1.0f; }},
    {"config: pc_range is empty", [](ModelConfig* c) { c->pc_range[5] = c->pc_range[2]; }},
    // The heads block (a config with a decoder).
    {"config: head_levels[0] = 0 not in [1, 4096]", [](ModelConfig* c) { c->head_levels[0] = 0; }},
    {"config: head_levels[2] = 4097 not in [1, 4096]", [](ModelConfig* c) { c->head_levels[2] = 4097; }},
    {"config: head_fuse 4097 not in [1, 4096]", [](ModelConfig* c) { c->head_fuse = 4097; }},
    {"config: head_up[0] = 0 not in [1, 4096]", [](ModelConfig* c) { c->head_up[0] = 0; }},
    {"config: occ_dim 0 not in [1, 4096]", [](ModelConfig* c) { c->occ_dim = 0; }},
    {"config: occ_dim 4097 not in [1, 4096]", [](ModelConfig* c) { c->occ_dim = 4097; }},
    {"config: occ_vol_dim 0 not in [1, 1024]", [](ModelConfig* c) { c->occ_vol_dim = 0; }},
    {"config: occ_vol_dim 1025 not in [1, 1024]", [](ModelConfig* c) { c->occ_vol_dim = 1025; }},
    {"config: occ_dim 2 too small to halve over 3 stages", [](ModelConfig* c) { c->occ_dim = 2, c->occ_up = 3; }},
    {"config: occ_refine 9 not in [0, 8]", [](ModelConfig* c) { c->occ_refine = 9; }},
    {"config: occ_grid[0] = 1025 not in [1, 1024]", [](ModelConfig* c) { c->occ_grid[0] = 1025; }},
    {"config: occ_range[5] not finite", [](ModelConfig* c) { c->occ_range[5] = std::nanf(""); }},
    {"config: occ_range is empty", [](ModelConfig* c) { c->occ_range[3] = c->occ_range[0]; }},
    {"config: occ_range is empty", [](ModelConfig* c) { c->occ_range[5] = c->occ_range[2] - 1.0f; }},
};

TEST(Config, EveryRangeCheckGivesItsOwnMessage) {
  ModelConfig c = preset("tiny");
  ASSERT_TRUE(validate_config(c).ok());
  for (const BadField& f : kBadFields) {
    c = preset("tiny");
    f.mutate(&c);
    const Status st = validate_config(c);
    EXPECT_EQ(st.code, StatusCode::kBadModelFile) << f.message;
    EXPECT_EQ(std::string(st.message), std::string("bad model file: ") + f.message);
  }
  // The learned-position encoder passes with no registers and theta 0 (the rows above fail
  // for exactly those two fields).
  c = preset("tiny");
  c.vit_kind = static_cast<uint32_t>(VitKind::kLearnedPos), c.vit_registers = 0, c.vit_rope_theta = 0.0f;
  EXPECT_TRUE(validate_config(c).ok()) << validate_config(c).message;
}

TEST(Config, HeadsBlockIsValidatedOnlyWithADecoder) {
  ModelConfig c = preset("tiny");
  c.head_fuse = 0;
  EXPECT_TRUE(rejects(c, "head_fuse"));
  c = preset("tiny");
  c.head_levels[3] = 0;
  EXPECT_TRUE(rejects(c, "head_levels[3]"));
  c = preset("tiny");
  c.head_up[1] = 5000;
  EXPECT_TRUE(rejects(c, "head_up[1]"));
  c = preset("tiny");
  c.occ_up = kMaxOccUp + 1;
  EXPECT_TRUE(rejects(c, "occ_up"));
  c = preset("tiny");
  c.occ_up = 0;  // without upsampling the volume keeps the plane's channels
  EXPECT_TRUE(rejects(c, "occ_vol_dim"));
  c.occ_vol_dim = c.occ_dim;
  EXPECT_TRUE(validate_config(c).ok());
  c = preset("tiny");
  c.occ_grid[2] = 0;
  EXPECT_TRUE(rejects(c, "occ_grid[2]"));
  c = preset("tiny");
  c.occ_range[4] = c.occ_range[1];
  EXPECT_TRUE(rejects(c, "occ_range"));
  c = preset("tiny");
  c.occ_range[0] = std::numeric_limits<float>::infinity();
  EXPECT_TRUE(rejects(c, "occ_range[0]"));
  // A tokenizer-only config needs no heads: zero is fine, and its JSON may omit them.
  c = preset("tiny");
  c.dec_blocks = c.dec_dim = c.dec_heads = 0;
  std::memset(c.head_levels, 0, sizeof c.head_levels);
  c.head_fuse = c.occ_dim = c.occ_vol_dim = 0;
  EXPECT_TRUE(validate_config(c).ok());
  std::string json = config_to_json(c);
  json = json.substr(0, json.find(", \"head_fuse\"")) + json.substr(json.find(", \"pc_range\""));
  ModelConfig back;
  Status st = config_from_json(json, &back);
  EXPECT_TRUE(st.ok()) << st.message << "\n" << json;
  // With a decoder every heads field is required.
  json = config_to_json(preset("tiny"));
  const size_t at = json.find(", \"occ_range\"");
  json = json.substr(0, at) + json.substr(json.find("]", at) + 1);
  st = config_from_json(json, &back);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(std::string(st.message).find("occ_range"), std::string::npos) << st.message << "\n" << json;
}

TEST(Config, ValidateRejectsTokPatchThatWrapsAround) {
  // 32 * tok_patch is computed in uint32: with tok_patch = 2^27 + 1 it wraps to 32, so a
  // 32x32 BEV grid "matches" a patch size of 134217729 cells. The sizes do not fit
  // together (32x32 tokens of 134217729x134217729 cells from a 32x32 grid); validation
  // must reject it.
  ModelConfig c = preset("tiny");
  c.tok_patch = (1u << 27) + 1;
  c.bev_h = c.bev_w = 32;
  EXPECT_TRUE(rejects(c, "tok_patch"));
  // 2^27 wraps to 0: a 0x0 BEV grid.
  c.tok_patch = 1u << 27;
  c.bev_h = c.bev_w = 0;
  EXPECT_TRUE(rejects(c, "bev"));
}

}  // namespace
}  // namespace dtrt
