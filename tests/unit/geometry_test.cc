// Rig geometry (runtime/geometry/geometry.h) with the shipped nuscenes6 rig, checked
// against projections computed here from docs/model.md §3.
#include "runtime/geometry/geometry.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "host/rig_file.h"
#include "runtime/core/config.h"

namespace dtrt {
namespace {

const double kPi = 3.14159265358979323846;

const Rig& nuscenes6() {
  static Rig rig;
  static bool loaded = false;
  if (!loaded) {
    Status st = load_rig_file("firmware/rigs/nuscenes6.json", &rig);
    EXPECT_TRUE(st.ok()) << st.message << " (tests run from the repo root)";
    loaded = true;
  }
  return rig;
}

int cam_index(const Rig& rig, const char* name) {
  for (uint32_t c = 0; c < rig.n_cams; ++c)
    if (std::strcmp(rig.cams[c].name, name) == 0) return static_cast<int>(c);
  ADD_FAILURE() << "no camera " << name;
  return 0;
}

// R(q) of docs/model.md §3 for the normalised quaternion (w, x, y, z).
void rotation(const RigCamera& cam, double R[9]) {
  double w = cam.rotation[0], x = cam.rotation[1], y = cam.rotation[2], z = cam.rotation[3];
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  w /= n, x /= n, y /= n, z /= n;
  const double r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
                       2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                       2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
  std::memcpy(R, r, sizeof r);
}

// Camera-frame point (OpenCV axes) to ego: t + R p.
void cam_to_ego(const RigCamera& cam, const double p[3], double out[3]) {
  double R[9];
  rotation(cam, R);
  for (int i = 0; i < 3; ++i) out[i] = cam.translation[i] + R[3 * i] * p[0] + R[3 * i + 1] * p[1] + R[3 * i + 2] * p[2];
}

// Ego point to model-input pixel with our own K' = diag(img_w/W, img_h/H, 1) K and R^T (p - t).
struct Proj {
  double u, v, depth;  // pixels
};
Proj project(const RigCamera& cam, uint32_t img_w, uint32_t img_h, const double e[3]) {
  double R[9];
  rotation(cam, R);
  const double d[3] = {e[0] - cam.translation[0], e[1] - cam.translation[1], e[2] - cam.translation[2]};
  double c[3];
  for (int i = 0; i < 3; ++i) c[i] = R[i] * d[0] + R[3 + i] * d[1] + R[6 + i] * d[2];  // R^T d
  const double sx = static_cast<double>(img_w) / cam.width, sy = static_cast<double>(img_h) / cam.height;
  const double fx = cam.K[0] * sx, s = cam.K[1] * sx, cx = cam.K[2] * sx, fy = cam.K[4] * sy, cy = cam.K[5] * sy;
  const double z = c[2] > 1e-5 ? c[2] : 1e-5;
  return Proj{(fx * c[0] + s * c[1] + cx * c[2]) / z, (fy * c[1] + cy * c[2]) / z, c[2]};
}

// Applies a row-major 4x4 lidar2img to an ego point.
Proj apply(const double M[16], const double e[3]) {
  double p[4];
  for (int i = 0; i < 4; ++i) p[i] = M[4 * i] * e[0] + M[4 * i + 1] * e[1] + M[4 * i + 2] * e[2] + M[4 * i + 3];
  return Proj{p[0] / p[2], p[1] / p[2], p[2]};
}

bool visible(const Proj& p, uint32_t img_w, uint32_t img_h) {
  return p.depth > 1e-5 && p.u > 0 && p.u < img_w && p.v > 0 && p.v < img_h;
}

class GeometryTest : public ::testing::TestWithParam<const char*> {
 protected:
  void SetUp() override {
    ASSERT_TRUE(preset_config(GetParam(), &cfg_));
    ASSERT_EQ(nuscenes6().n_cams, 6u);
  }
  double pc(int i) const { return static_cast<double>(cfg_.pc_range[i]); }
  ModelConfig cfg_;
};

TEST_P(GeometryTest, CentreLinePointMapsToPrincipalPoint) {
  const Rig& rig = nuscenes6();
  const RigCamera& cam = rig.cams[cam_index(rig, "CAM_FRONT")];
  double M[16];
  camera_lidar2img(cam, cfg_.img_w, cfg_.img_h, M);
  const double sx = static_cast<double>(cfg_.img_w) / cam.width, sy = static_cast<double>(cfg_.img_h) / cam.height;
  const double cx = cam.K[2] * sx, cy = cam.K[5] * sy, fx = cam.K[0] * sx, fy = cam.K[4] * sy;
  // 10 m along the optical axis.
  const double axis[3] = {0, 0, 10};
  double e[3];
  cam_to_ego(cam, axis, e);
  EXPECT_GT(e[0], cam.translation[0] + 9.9) << "CAM_FRONT looks along +x";
  Proj p = apply(M, e);
  EXPECT_NEAR(p.u, cx, 1e-6);
  EXPECT_NEAR(p.v, cy, 1e-6);
  EXPECT_NEAR(p.depth, 10.0, 1e-9);
  // An off-axis point: camera (1, -0.5, 10) -> (cx + fx/10, cy - fy/20).
  const double off[3] = {1.0, -0.5, 10.0};
  cam_to_ego(cam, off, e);
  p = apply(M, e);
  EXPECT_NEAR(p.u, cx + fx * 0.1, 1e-6);
  EXPECT_NEAR(p.v, cy - fy * 0.05, 1e-6);
  // The last row is (0, 0, 0, 1).
  EXPECT_EQ(M[12], 0.0);
  EXPECT_EQ(M[13], 0.0);
  EXPECT_EQ(M[14], 0.0);
  EXPECT_EQ(M[15], 1.0);
  // Every camera: its own axis point lands on its own principal point.
  for (uint32_t c = 0; c < rig.n_cams; ++c) {
    const RigCamera& k = rig.cams[c];
    camera_lidar2img(k, cfg_.img_w, cfg_.img_h, M);
    cam_to_ego(k, axis, e);
    p = apply(M, e);
    EXPECT_NEAR(p.u, k.K[2] * sx, 1e-6) << k.name;
    EXPECT_NEAR(p.v, k.K[5] * sy, 1e-6) << k.name;
  }
}

TEST_P(GeometryTest, PointBehindCameraIsNotVisible) {
  const Rig& rig = nuscenes6();
  const RigCamera& cam = rig.cams[cam_index(rig, "CAM_FRONT")];
  double M[16];
  camera_lidar2img(cam, cfg_.img_w, cfg_.img_h, M);
  const double behind[3] = {0, 0, -10};
  double e[3];
  cam_to_ego(cam, behind, e);
  const Proj p = apply(M, e);
  EXPECT_NEAR(p.depth, -10.0, 1e-9);
  EXPECT_FALSE(visible(p, cfg_.img_w, cfg_.img_h));
  // Its naive projection would land on the principal point: only the depth test rejects it.
  EXPECT_NEAR(p.u, cam.K[2] * cfg_.img_w / cam.width, 1e-6);
}

TEST_P(GeometryTest, CellCentresAndAnchors) {
  double x, y;
  bev_cell_centre(cfg_, 0, 0, &x, &y);
  const double cell = 102.4 / cfg_.bev_w;
  EXPECT_NEAR(x, -51.2 + 0.5 * cell, 1e-5);
  EXPECT_NEAR(y, -51.2 + 0.5 * cell, 1e-5);
  bev_cell_centre(cfg_, 3, cfg_.bev_w - 1, &x, &y);  // h -> y, w -> x
  EXPECT_NEAR(x, 51.2 - 0.5 * cell, 1e-5);
  EXPECT_NEAR(y, -51.2 + 3.5 * cell, 1e-5);
  // BEVFormer's pillar: linspace(0.5, 7.5, 4) above z0 = -5 m (not the cell centres -4, -2, 0, 2).
  const double z[4] = {-4.5, -5.0 + 0.5 + 7.0 / 3.0, -5.0 + 0.5 + 14.0 / 3.0, 2.5};
  for (uint32_t k = 0; k < 4; ++k) EXPECT_NEAR(z_anchor(cfg_, k), z[k], 1e-12) << k;
  EXPECT_NEAR(z_anchor(cfg_, 1), -2.1666667, 1e-6);
  EXPECT_NEAR(z_anchor(cfg_, 2), 0.1666667, 1e-6);
  // One anchor: numpy's linspace(0.5, H - 0.5, 1) is [0.5] (its start), so z0 + 0.5, as the
  // reference's pillar_heights gives; not the middle of the range.
  ModelConfig one = cfg_;
  one.z_anchors = 1;
  ASSERT_TRUE(validate_config(one).ok());
  EXPECT_EQ(z_anchor(one, 0), -4.5);
}

TEST_P(GeometryTest, ReferencePointsVisibilityAndCounts) {
  const Rig& rig = nuscenes6();
  const uint32_t N = cfg_bev_cells(cfg_), Z = cfg_.z_anchors, nc = cfg_.n_cams;
  std::vector<float> ref(static_cast<size_t>(nc) * N * Z * 2, -7.0f);
  std::vector<uint8_t> vis(static_cast<size_t>(nc) * N, 0xee), count(N, 0xee);
  compute_reference_points(cfg_, rig, ref.data(), vis.data(), count.data());

  // Against our own projection of every anchor of every cell into every camera.
  size_t vis_mismatch = 0, ref_bad = 0;
  for (uint32_t n = 0; n < N; ++n) {
    uint32_t seen = 0;
    const uint32_t h = n / cfg_.bev_w, w = n % cfg_.bev_w;
    const double e0 = pc(0) + (w + 0.5) / cfg_.bev_w * (pc(3) - pc(0));
    const double e1 = pc(1) + (h + 0.5) / cfg_.bev_h * (pc(4) - pc(1));
    for (uint32_t c = 0; c < nc; ++c) {
      const uint8_t vi = vis[static_cast<size_t>(c) * N + n];
      ASSERT_LE(vi, 1u);
      seen += vi;
      bool any = false;
      for (uint32_t k = 0; k < Z; ++k) {
        const double e[3] = {e0, e1, pc(2) + 0.5 + k * (pc(5) - pc(2) - 1.0) / (Z - 1)};  // BEVFormer's pillar
        const Proj p = project(rig.cams[c], cfg_.img_w, cfg_.img_h, e);
        const bool v = visible(p, cfg_.img_w, cfg_.img_h);
        any = any || v;
        const float* r = &ref[((static_cast<size_t>(c) * N + n) * Z + k) * 2];
        if (v) {
          // Visible anchors: normalised coordinates strictly inside (0, 1), equal to ours.
          if (!(r[0] > 0.0f && r[0] < 1.0f && r[1] > 0.0f && r[1] < 1.0f)) ++ref_bad;
          if (std::fabs(r[0] - p.u / cfg_.img_w) > 1e-5 || std::fabs(r[1] - p.v / cfg_.img_h) > 1e-5) ++ref_bad;
        }
      }
      if (any != (vi == 1)) ++vis_mismatch;
    }
    ASSERT_EQ(count[n], seen) << "cell " << n << ": count is not the sum of vis over cameras";
  }
  EXPECT_EQ(vis_mismatch, 0u);
  EXPECT_EQ(ref_bad, 0u);

  // Cells right in front (x = +20 m, y ~ 0) and right behind (x = -20 m).
  const int front = cam_index(rig, "CAM_FRONT"), back = cam_index(rig, "CAM_BACK");
  const double cell = 102.4 / cfg_.bev_w;
  const uint32_t w_front = static_cast<uint32_t>((20.0 + 51.2) / cell), w_back = static_cast<uint32_t>((-20.0 + 51.2) / cell);
  for (uint32_t h : {cfg_.bev_h / 2 - 1, cfg_.bev_h / 2}) {
    double x, y;
    bev_cell_centre(cfg_, h, w_front, &x, &y);
    ASSERT_NEAR(x, 20.0, cell);
    ASSERT_LT(std::fabs(y), cell);
    const uint32_t nf = h * cfg_.bev_w + w_front;
    EXPECT_EQ(vis[static_cast<size_t>(front) * N + nf], 1) << "CAM_FRONT must see (" << x << ", " << y << ")";
    EXPECT_EQ(vis[static_cast<size_t>(back) * N + nf], 0) << "CAM_BACK must not see (" << x << ", " << y << ")";
    bev_cell_centre(cfg_, h, w_back, &x, &y);
    ASSERT_NEAR(x, -20.0, cell);
    const uint32_t nb = h * cfg_.bev_w + w_back;
    EXPECT_EQ(vis[static_cast<size_t>(back) * N + nb], 1) << "CAM_BACK must see (" << x << ", " << y << ")";
    for (uint32_t c = 0; c < nc; ++c) {
      if (static_cast<int>(c) == back) continue;
      EXPECT_EQ(vis[static_cast<size_t>(c) * N + nb], 0) << rig.cams[c].name << " sees (" << x << ", " << y << ")";
    }
    EXPECT_EQ(count[nb], 1);
  }

  // Coverage: the six cameras see almost all of the grid.
  size_t covered = 0;
  for (uint32_t n = 0; n < N; ++n) covered += count[n] > 0;
  const double frac = static_cast<double>(covered) / N;
  std::printf("[geometry] %s: %.4f of %u BEV cells seen by >= 1 camera\n", cfg_.preset, frac, N);
  EXPECT_GT(frac, 0.9);
  EXPECT_LT(frac, 1.0) << "the car's own footprint and the gaps next to it are blind";
}

TEST_P(GeometryTest, FourierFeatures) {
  const uint32_t N = cfg_bev_cells(cfg_), F = cfg_.pos_freqs;
  std::vector<float> f(static_cast<size_t>(N) * 4 * F, 9.0f);
  bev_fourier_features(cfg_, f.data());
  for (float v : f) ASSERT_TRUE(v >= -1.0f && v <= 1.0f) << v;
  for (uint32_t h = 0; h < cfg_.bev_h; h += 7)
    for (uint32_t w = 0; w < cfg_.bev_w; w += 5) {
      const float* r = &f[(static_cast<size_t>(h) * cfg_.bev_w + w) * 4 * F];
      // The first feature with the nominal numbers: x in metres, period 102.4 m.
      const double x_nominal = -51.2 + (w + 0.5) / cfg_.bev_w * 102.4;
      EXPECT_NEAR(r[0], std::sin(2 * kPi * x_nominal / 102.4), 1e-6) << h << "," << w;
      // All features, from the config's float pc_range (the high frequencies are
      // sensitive to the 1e-8 relative difference between 51.2f and 51.2).
      const double x = pc(0) + (w + 0.5) / cfg_.bev_w * (pc(3) - pc(0));
      const double y = pc(1) + (h + 0.5) / cfg_.bev_h * (pc(4) - pc(1));
      for (uint32_t k = 0; k < F; ++k) {
        const double ox = 2 * kPi * std::pow(2.0, k) / (pc(3) - pc(0)), oy = 2 * kPi * std::pow(2.0, k) / (pc(4) - pc(1));
        ASSERT_NEAR(r[k], std::sin(ox * x), 1e-6) << "sin x, k " << k;
        ASSERT_NEAR(r[F + k], std::cos(ox * x), 1e-6) << "cos x, k " << k;
        ASSERT_NEAR(r[2 * F + k], std::sin(oy * y), 1e-6) << "sin y, k " << k;
        ASSERT_NEAR(r[3 * F + k], std::cos(oy * y), 1e-6) << "cos y, k " << k;
      }
    }
}

INSTANTIATE_TEST_SUITE_P(Geometry, GeometryTest, ::testing::Values("tiny", "ecu"),
                         [](const ::testing::TestParamInfo<const char*>& i) { return std::string(i.param); });

}  // namespace
}  // namespace dtrt
