// The strict visibility rule 0 < u < 1, 0 < v < 1 (u, v: pixel / image size; docs/model.md
// §3 and §6) checked AT the image border, and a dropped camera (camera_valid bit clear)
// checked against a rig in which that camera sees nothing.
//
// Border rigs: every camera looks straight down (cam→ego rotation 180° about x: quaternion
// (0, 1, 0, 0), an exact ±1 matrix) from right above one BEV cell centre, with fx = fy = 1 and
// the principal point on an image border. Every number on the projection path is then a
// short dyadic fraction (cell centres are float pc_range values times (w + 0.5)/bev_w, the
// slice heights are exact), so the cell below the camera projects to u (or v) = 0 or 1
// EXACTLY in double; the tests assert that exactness first (else they would test nothing),
// then that the border point is not visible while its neighbour on the inner side is.
#include <gtest/gtest.h>

#include <cstring>
#include <vector>

#include "host/host_runtime.h"
#include "host/model_writer.h"
#include "host/rig_file.h"
#include "host/seeded_init.h"
#include "host/synthetic_scene.h"
#include "runtime/geometry/geometry.h"
#include "runtime/geometry/view_geometry.h"

namespace dtrt {
namespace {

// Six identical cameras above the centre of cell (h0, w0) at height cam_z, looking down,
// principal point (cx, cy) in model-input pixels.
Rig border_rig(const ModelConfig& c, uint32_t h0, uint32_t w0, double cam_z, double cx, double cy) {
  Rig rig;
  std::memset(&rig, 0, sizeof rig);
  std::snprintf(rig.name, sizeof rig.name, "border");
  rig.n_cams = c.n_cams;
  double x, y;
  bev_cell_centre(c, h0, w0, &x, &y);
  for (uint32_t i = 0; i < c.n_cams; ++i) {
    RigCamera& k = rig.cams[i];
    std::snprintf(k.name, sizeof k.name, "DOWN_%u", i);
    std::snprintf(k.source, sizeof k.source, "synthetic");
    k.width = c.img_w, k.height = c.img_h;  // K at the model input: no rescaling
    const double K[9] = {1, 0, cx, 0, 1, cy, 0, 0, 1};
    std::memcpy(k.K, K, sizeof K);
    k.translation[0] = x, k.translation[1] = y, k.translation[2] = cam_z;
    k.rotation[0] = 0, k.rotation[1] = 1, k.rotation[2] = 0, k.rotation[3] = 0;
  }
  EXPECT_TRUE(validate_rig(rig).ok());
  return rig;
}

// The encoder's cell visibility (compute_reference_points): the camera 2 m above the lowest
// pillar anchor (-4.5 m; the others are above the camera, behind it), principal point on the
// right border (u = 1) or the left one (u = 0).
TEST(VisibilityBorder, EncoderCellOnTheImageBorderIsNotVisible) {
  ModelConfig c;
  ASSERT_TRUE(preset_config("tiny", &c));
  const uint32_t N = cfg_bev_cells(c), Z = c.z_anchors, h0 = 40, w0 = 40;
  ASSERT_EQ(z_anchor(c, 0), -4.5);
  for (double cx : {static_cast<double>(c.img_w), 0.0}) {
    const Rig rig = border_rig(c, h0, w0, -2.5, cx, c.img_h / 2.0);
    std::vector<float> ref(static_cast<size_t>(c.n_cams) * N * Z * 2);
    std::vector<uint8_t> vis(static_cast<size_t>(c.n_cams) * N), count(N);
    compute_reference_points(c, rig, ref.data(), vis.data(), count.data());
    const uint32_t n0 = h0 * c.bev_w + w0;
    const float u = ref[(static_cast<size_t>(n0) * Z + 0) * 2], v = ref[(static_cast<size_t>(n0) * Z + 0) * 2 + 1];
    ASSERT_EQ(u, cx > 0 ? 1.0f : 0.0f) << "the rig must put the cell exactly on the border";
    ASSERT_EQ(v, 0.5f);
    EXPECT_EQ(vis[n0], 0) << "u = " << u << " is on the border: outside by the strict rule";
    EXPECT_EQ(count[n0], 0);
    // The neighbour on the inner side (u < 1, resp. u > 0) is visible: the rig is not blind.
    const uint32_t n_in = h0 * c.bev_w + (cx > 0 ? w0 - 1 : w0 + 1);
    EXPECT_EQ(vis[n_in], 1);
    EXPECT_EQ(count[n_in], c.n_cams);
  }
}

// The decoder's token visibility (compute_token_visibility, 8 slices from -4.5 m): the camera
// 0.5 m above the lowest slice, principal point on the top border (v = 0) or, with the
// camera above the token's other corner, the bottom one (v = 1). The token's other cells lie
// outside (v < 0, resp. > 1), so the token's bit is the border cell's.
TEST(VisibilityBorder, DecoderTokenOnTheImageBorderIsNotVisible) {
  ModelConfig c;
  ASSERT_TRUE(preset_config("tiny", &c));
  const uint32_t p = c.tok_patch, ti = 10, tj = 20;
  ASSERT_EQ(vis_slice_z(c, 0), -4.5);
  for (bool top : {true, false}) {
    // v = (ty - y) / depth / img_h + cy / img_h: cy = 0 puts the camera's own cell at v = 0
    // and the token's cells of larger y at v < 0; cy = img_h the converse.
    const uint32_t h0 = top ? p * ti : p * ti + p - 1, w0 = p * tj;
    const Rig rig = border_rig(c, h0, w0, -4.0, c.img_w / 2.0, top ? 0.0 : static_cast<double>(c.img_h));
    std::vector<uint8_t> cells(static_cast<size_t>(c.n_cams) * c.bev_h * c.bev_w), tok(static_cast<size_t>(c.n_cams) * 1024);
    compute_cell_visibility(c, rig, cells.data());
    compute_token_visibility(c, rig, tok.data());
    double l2i[16];
    camera_lidar2img(rig.cams[0], c.img_w, c.img_h, l2i);
    double x, y;
    bev_cell_centre(c, h0, w0, &x, &y);
    const double z = vis_slice_z(c, 0);
    const double q1 = l2i[4] * x + l2i[5] * y + l2i[6] * z + l2i[7], d = l2i[8] * x + l2i[9] * y + l2i[10] * z + l2i[11];
    ASSERT_EQ(d, 0.5);
    ASSERT_EQ(q1 / d / c.img_h, top ? 0.0 : 1.0) << "the rig must put the cell exactly on the border";
    EXPECT_EQ(cells[static_cast<size_t>(h0) * c.bev_w + w0], 0) << "cell on the border: outside";
    EXPECT_EQ(tok[ti * 32 + tj], 0) << "token whose only candidate cells are on the border or outside";
    // The cell one row inwards is visible (and so is its token): the rig is not blind.
    const uint32_t h_in = top ? h0 - 1 : h0 + 1;
    EXPECT_EQ(cells[static_cast<size_t>(h_in) * c.bev_w + w0], 1);
    EXPECT_EQ(tok[(top ? ti - 1 : ti + 1) * 32 + tj], 1);
  }
}

// A dropped camera (its camera_valid bit clear) gives the tokens of a rig in which that
// camera sees no cell, bit for bit: it is left out of the sampling AND of the per-cell
// camera count the cross-attention divides by (BEVFormer's count of cameras that see the
// cell, recomputed without the dropped one).
TEST(VisibilityBorder, DroppedCameraEqualsACameraThatSeesNothing) {
  ModelConfig cfg;
  ASSERT_TRUE(preset_config("tiny", &cfg));
  std::vector<ModelTensor> ts;
  for (const NamedTensor& t : make_seeded_weights(cfg, 5)) ts.push_back(to_model_tensor(t));
  HostModel model;
  ASSERT_TRUE(model_from_tensors(cfg, ts, &model).ok());
  Rig rig, blind;
  ASSERT_TRUE(load_rig_file("firmware/rigs/nuscenes6.json", &rig).ok());
  blind = rig;
  // Camera 2, 1 km up and looking up (identity rotation: its optical axis is ego +z): every
  // point of the BEV volume is behind it.
  blind.cams[2].translation[2] = 1000.0;
  blind.cams[2].rotation[0] = 1, blind.cams[2].rotation[1] = blind.cams[2].rotation[2] = blind.cams[2].rotation[3] = 0;
  std::vector<uint8_t> vis(static_cast<size_t>(cfg.n_cams) * cfg_bev_cells(cfg)), vis_b(vis.size());
  compute_cell_visibility(cfg, rig, vis.data());
  compute_cell_visibility(cfg, blind, vis_b.data());
  int seen2 = 0, seen2_b = 0, shared = 0;
  for (uint32_t n = 0; n < cfg_bev_cells(cfg); ++n) {
    seen2 += vis[2 * cfg_bev_cells(cfg) + n], seen2_b += vis_b[2 * cfg_bev_cells(cfg) + n];
    int k = 0;
    for (uint32_t cam = 0; cam < cfg.n_cams; ++cam) k += vis[cam * cfg_bev_cells(cfg) + n];
    shared += vis[2 * cfg_bev_cells(cfg) + n] && k > 1;
  }
  ASSERT_GT(seen2, 0);
  ASSERT_EQ(seen2_b, 0) << "the blind camera must see nothing";
  ASSERT_GT(shared, 0) << "some cell camera 2 sees is seen by another camera too (its count matters)";

  auto tokens = [&](const Rig& r, uint32_t valid) {
    HostPipeline ht;
    const Status st = make_pipeline(model.file, r, PipelineOptions(), &ht);
    EXPECT_TRUE(st.ok()) << st.message;
    std::vector<float> frames(static_cast<size_t>(ht.pipe->input().numel()));
    EXPECT_TRUE(render_synthetic_frames(rig, cfg.img_h, cfg.img_w, 21, frames.data()).ok());
    std::memcpy(ht.pipe->input().data, frames.data(), frames.size() * sizeof(float));
    EXPECT_TRUE(ht.pipe->run(valid).ok());
    const TensorView t = ht.pipe->scene_tokens();
    return std::vector<float>(t.f32(), t.f32() + t.numel());
  };
  const std::vector<float> dropped = tokens(rig, 0x3fu & ~(1u << 2)), blind_all = tokens(blind, 0x3fu);
  ASSERT_EQ(dropped.size(), blind_all.size());
  size_t diff = 0;
  for (size_t i = 0; i < dropped.size(); ++i) diff += dropped[i] != blind_all[i];
  EXPECT_EQ(diff, 0u) << "camera 2 dropped vs camera 2 blind: " << diff << " of " << dropped.size() << " values differ";
  EXPECT_NE(dropped, tokens(rig, 0x3fu)) << "dropping camera 2 must change the tokens";
}

}  // namespace
}  // namespace dtrt

namespace dtrt {
namespace {

// K moved to another image size: columns by the width ratio, rows by the height ratio (the
// shipped rigs keep the aspect ratio, where a mix-up of the two would not show).
TEST(VisibilityBorder, IntrinsicsScaleRowsAndColumnsByTheirOwnRatio) {
  const double K[9] = {1266.4, 0.5, 816.3, 0, 1266.4, 491.5, 0, 0, 1};
  double out[9];
  scale_intrinsics(K, 1600, 900, 704, 256, out);
  const double sx = 704.0 / 1600.0, sy = 256.0 / 900.0;
  EXPECT_DOUBLE_EQ(out[0], K[0] * sx);
  EXPECT_DOUBLE_EQ(out[1], K[1] * sx);
  EXPECT_DOUBLE_EQ(out[2], K[2] * sx);
  EXPECT_DOUBLE_EQ(out[4], K[4] * sy);
  EXPECT_DOUBLE_EQ(out[5], K[5] * sy);
  EXPECT_EQ(out[6], 0.0);
  EXPECT_EQ(out[8], 1.0);
}

}  // namespace
}  // namespace dtrt
