// Decoder geometry and attention schedule: Plücker rays, the token visibility mask M
// (runtime/geometry/view_geometry.h) and the clean tile schedule (runtime/graph/decoder_tiles.h),
// on the nuscenes6 rig and on randomly perturbed rigs.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "runtime/core/config.h"
#include "runtime/geometry/geometry.h"
#include "runtime/geometry/view_geometry.h"
#include "runtime/graph/decoder_tiles.h"
#include "runtime/kernels/ref/masked_attention.h"
#include "runtime/kernels/ref/msda.h"
#include "tests/unit/test_rig.h"

namespace dtrt {
namespace {


ModelConfig preset(const char* name) {
  ModelConfig c;
  EXPECT_TRUE(preset_config(name, &c));
  return c;
}

// A rig like nuscenes6 with every camera turned by a random yaw and moved a little.
Rig perturbed(uint32_t seed) {
  Rig rig = nuscenes6();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> yaw(-0.6, 0.6), shift(-0.5, 0.5);
  for (uint32_t c = 0; c < rig.n_cams; ++c) {
    RigCamera& cam = rig.cams[c];
    const Eigen::Quaterniond q(cam.rotation[0], cam.rotation[1], cam.rotation[2], cam.rotation[3]);
    const Eigen::Quaterniond r = Eigen::Quaterniond(Eigen::AngleAxisd(yaw(rng), Eigen::Vector3d::UnitZ())) * q.normalized();
    cam.rotation[0] = r.w(), cam.rotation[1] = r.x(), cam.rotation[2] = r.y(), cam.rotation[3] = r.z();
    for (int i = 0; i < 3; ++i) cam.translation[i] += shift(rng);
  }
  return rig;
}

TEST(PluckerRays, UnitDirectionMomentAndReprojection) {
  for (const char* name : {"tiny", "ecu"}) {
    const ModelConfig c = preset(name);
    const Rig rig = nuscenes6();
    const uint32_t hp = cfg_hp(c), wp = cfg_wp(c);
    std::vector<float> rays(static_cast<size_t>(c.n_cams) * hp * wp * 6);
    compute_plucker_rays(c, rig, rays.data());
    for (uint32_t cam = 0; cam < c.n_cams; ++cam) {
      double l2i[16];
      camera_lidar2img(rig.cams[cam], c.img_w, c.img_h, l2i);
      const Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> M(l2i);
      const Eigen::Vector3d t(rig.cams[cam].translation[0], rig.cams[cam].translation[1], rig.cams[cam].translation[2]);
      for (uint32_t py = 0; py < hp; ++py)
        for (uint32_t px = 0; px < wp; ++px) {
          const float* r = &rays[(static_cast<size_t>(cam) * hp * wp + py * wp + px) * 6];
          const Eigen::Vector3d d(r[0], r[1], r[2]), m(r[3], r[4], r[5]);
          EXPECT_NEAR(d.norm(), 1.0, 1e-6);
          EXPECT_NEAR((m - t.cross(d)).norm(), 0.0, 1e-5);
          EXPECT_NEAR(m.dot(d), 0.0, 1e-5);
          // A point 10 m along the ray projects onto the patch centre.
          const Eigen::Vector3d X = t + 10.0 * d;
          const Eigen::Vector4d q = M * Eigen::Vector4d(X(0), X(1), X(2), 1.0);
          ASSERT_GT(q(2), 0.0);
          EXPECT_NEAR(q(0) / q(2), 16.0 * px + 8.0, 2e-3) << name << " cam " << cam;
          EXPECT_NEAR(q(1) / q(2), 16.0 * py + 8.0, 2e-3) << name << " cam " << cam;
        }
    }
  }
  // The front camera's central ray looks forward (+x), the back camera's backward.
  const ModelConfig c = preset("tiny");
  std::vector<float> rays(static_cast<size_t>(c.n_cams) * cfg_np(c) * 6);
  compute_plucker_rays(c, nuscenes6(), rays.data());
  const size_t centre = (cfg_hp(c) / 2) * cfg_wp(c) + cfg_wp(c) / 2;
  EXPECT_GT(rays[centre * 6], 0.95f);                        // CAM_FRONT
  EXPECT_LT(rays[(3 * cfg_np(c) + centre) * 6], -0.95f);     // CAM_BACK
}

// The pixel-centre convention (docs/model.md §3, "Pixel coordinates"): K maps a point to
// continuous image coordinates in which pixel (i, j) covers [i, i+1) × [j, j+1) and has its
// centre at (i + 0.5, j + 0.5). A camera of the tiny input size whose K needs no resize,
// looking along +x: fx = fy = 100, principal point (88, 24) = the centre of patch (5, 1)
// in that convention (16·5 + 8, 16·1 + 8); under the other convention (centres at integers)
// the patch centre would be at 16·px + 7.5 and this ray 0.005 rad off.
Rig pixel_centre_rig() {
  Rig rig = nuscenes6();
  RigCamera& cam = rig.cams[0];
  cam.width = 176, cam.height = 64;
  const double K[9] = {100, 0, 88, 0, 100, 24, 0, 0, 1};
  std::memcpy(cam.K, K, sizeof K);
  // cam→ego: camera z (forward) → ego +x, camera x (right) → ego −y, camera y (down) → ego −z.
  const double q[4] = {0.5, -0.5, 0.5, -0.5}, t[3] = {1.5, 0.0, 1.6};
  std::memcpy(cam.rotation, q, sizeof q);
  std::memcpy(cam.translation, t, sizeof t);
  return rig;
}

TEST(PixelCentres, PatchRayIsTheAnalyticRayThroughThePatchCentre) {
  const ModelConfig c = preset("tiny");
  const Rig rig = pixel_centre_rig();
  const uint32_t hp = cfg_hp(c), wp = cfg_wp(c);
  std::vector<float> rays(static_cast<size_t>(c.n_cams) * hp * wp * 6);
  compute_plucker_rays(c, rig, rays.data());
  for (uint32_t py = 0; py < hp; ++py)
    for (uint32_t px = 0; px < wp; ++px) {
      // Written out for this K and rotation: ego direction (1, −(u − 88)/100, −(v − 24)/100).
      const double u = 16.0 * px + 8.0, v = 16.0 * py + 8.0;
      const Eigen::Vector3d d = Eigen::Vector3d(1.0, -(u - 88.0) / 100.0, -(v - 24.0) / 100.0).normalized();
      const Eigen::Vector3d m = Eigen::Vector3d(1.5, 0.0, 1.6).cross(d);
      const float* r = &rays[(static_cast<size_t>(py) * wp + px) * 6];
      for (int i = 0; i < 3; ++i) {
        EXPECT_NEAR(r[i], d(i), 1e-6) << "patch (" << px << ", " << py << ") direction " << i;
        EXPECT_NEAR(r[3 + i], m(i), 1e-6) << "patch (" << px << ", " << py << ") moment " << i;
      }
      // The synthetic renderer's ray through the same continuous position (it renders pixel
      // (u, v) through (u + 0.5, v + 0.5)): the 16 pixel centres 16·px + k + 0.5 of a patch
      // average to 16·px + 8, and K⁻¹ is affine, so this is the patch's mean pixel ray.
      double o[3], dr[3];
      ASSERT_TRUE(camera_pixel_ray(rig.cams[0], c.img_h, c.img_w, u, v, o, dr).ok());
      for (int i = 0; i < 3; ++i) EXPECT_NEAR(r[i], dr[i], 1e-6);
    }
  const float* straight = &rays[(1 * wp + 5) * 6];  // patch (5, 1): the principal point
  EXPECT_EQ(straight[0], 1.0f);
  EXPECT_EQ(straight[1], 0.0f);
  EXPECT_EQ(straight[2], 0.0f);
}

// The encoder's projection and sampling use the same convention: a point on the ray through
// patch (px, py)'s centre projects (lidar2img, §3) to u = 16·px + 8, and the cross-attention's
// sampling (u/W, mmcv's align_corners = False: feature x of a W_l-wide level at (x + 0.5)/W_l)
// reads the stride-16 feature (px, py) alone, and on the stride-8 level the mean of the four
// features whose centres (8·x + 4) surround it.
TEST(PixelCentres, ProjectionAndSamplingPutThePatchCentreOnItsFeature) {
  const ModelConfig c = preset("tiny");
  const Rig rig = pixel_centre_rig();
  const uint32_t hp = cfg_hp(c), wp = cfg_wp(c);
  std::vector<float> rays(static_cast<size_t>(c.n_cams) * hp * wp * 6);
  compute_plucker_rays(c, rig, rays.data());
  double l2i[16];
  camera_lidar2img(rig.cams[0], c.img_w, c.img_h, l2i);
  const Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> M(l2i);
  // Two levels, value(x, y) = x + 100·y: level 0 stride 8 (2hp × 2wp), level 1 stride 16.
  const int32_t hw[4] = {static_cast<int32_t>(2 * hp), static_cast<int32_t>(2 * wp), static_cast<int32_t>(hp),
                         static_cast<int32_t>(wp)};
  const int64_t start[2] = {0, 4 * hp * wp};
  std::vector<float> value;
  for (int l = 0; l < 2; ++l)
    for (int32_t y = 0; y < hw[2 * l]; ++y)
      for (int32_t x = 0; x < hw[2 * l + 1]; ++x) value.push_back(static_cast<float>(x + 100 * y));
  const ref::MsdaLevels levels{2, hw, start};
  for (const auto& [px, py] : {std::pair<uint32_t, uint32_t>{0, 0}, {3, 2}, {5, 1}, {10, 3}}) {
    const float* r = &rays[(static_cast<size_t>(py) * wp + px) * 6];
    const Eigen::Vector3d X = Eigen::Vector3d(1.5, 0.0, 1.6) + 10.0 * Eigen::Vector3d(r[0], r[1], r[2]);
    const Eigen::Vector4d q = M * Eigen::Vector4d(X(0), X(1), X(2), 1.0);
    const double u = q(0) / q(2), v = q(1) / q(2);
    EXPECT_NEAR(u, 16.0 * px + 8.0, 1e-4);
    EXPECT_NEAR(v, 16.0 * py + 8.0, 1e-4);
    for (int l = 0; l < 2; ++l) {
      // One head, one point, weight 1, on level l only (the other level's weight 0).
      const float loc[4] = {static_cast<float>(u / c.img_w), static_cast<float>(v / c.img_h),
                            static_cast<float>(u / c.img_w), static_cast<float>(v / c.img_h)};
      const float aw[2] = {l == 0 ? 1.0f : 0.0f, l == 1 ? 1.0f : 0.0f};
      float out = 0;
      ref::msda_f32(value.data(), levels, 1, 1, loc, aw, 1, 1, &out, false);
      const double want = l == 1 ? px + 100.0 * py : (2.0 * px + 0.5) + 100.0 * (2.0 * py + 0.5);
      EXPECT_NEAR(out, want, 2e-3) << "level " << l << ", patch (" << px << ", " << py << ")";
    }
  }
}

// M recomputed here the long way: the camera frame by hand (Rᵀ(X − t)), then the pinhole.
TEST(TokenVisibility, MatchesADirectProjection) {
  for (const char* name : {"tiny", "ecu"}) {
    const ModelConfig c = preset(name);
    for (uint32_t seed = 0; seed < 3; ++seed) {
      const Rig rig = seed == 0 ? nuscenes6() : perturbed(seed);
      std::vector<uint8_t> vis(static_cast<size_t>(c.n_cams) * kSceneTokens);
      compute_token_visibility(c, rig, vis.data());
      int mismatches = 0;
      for (uint32_t cam = 0; cam < c.n_cams; ++cam) {
        const RigCamera& rc = rig.cams[cam];
        const double fx = rc.K[0] * c.img_w / rc.width, cx = rc.K[2] * c.img_w / rc.width;
        const double fy = rc.K[4] * c.img_h / rc.height, cy = rc.K[5] * c.img_h / rc.height, s = rc.K[1] * c.img_w / rc.width;
        const Eigen::Matrix3d R = Eigen::Quaterniond(rc.rotation[0], rc.rotation[1], rc.rotation[2], rc.rotation[3])
                                      .normalized()
                                      .toRotationMatrix();
        const Eigen::Vector3d t(rc.translation[0], rc.translation[1], rc.translation[2]);
        for (int32_t tok = 0; tok < kSceneTokens; ++tok) {
          bool any = false;
          const uint32_t i = static_cast<uint32_t>(tok) / kTokGrid, j = static_cast<uint32_t>(tok) % kTokGrid;
          for (uint32_t h = i * c.tok_patch; h < (i + 1) * c.tok_patch; ++h)
            for (uint32_t w = j * c.tok_patch; w < (j + 1) * c.tok_patch; ++w)
              for (uint32_t k = 0; k < 8; ++k) {
                const double x = -51.2 + (w + 0.5) / c.bev_w * 102.4, y = -51.2 + (h + 0.5) / c.bev_h * 102.4;
                const double z = -5.0 + (k + 0.5) / 8.0 * 8.0;
                const Eigen::Vector3d p = R.transpose() * (Eigen::Vector3d(x, y, z) - t);
                if (p(2) <= 1e-5) continue;
                const double u = (fx * p(0) + s * p(1) + cx * p(2)) / p(2), v = (fy * p(1) + cy * p(2)) / p(2);
                any = any || (u > 0 && u < c.img_w && v > 0 && v < c.img_h);
              }
          mismatches += any != (vis[cam * kSceneTokens + tok] != 0);
        }
      }
      EXPECT_EQ(mismatches, 0) << name << " rig " << seed;
    }
  }
}

// The paper's wedge figure: every camera sees a sector, neighbouring sectors overlap, and
// few tokens are seen by no camera.
TEST(TokenVisibility, Nuscenes6CoversTheScene) {
  const ModelConfig c = preset("ecu");
  std::vector<uint8_t> vis(static_cast<size_t>(c.n_cams) * kSceneTokens);
  compute_token_visibility(c, nuscenes6(), vis.data());
  int seen_by[9] = {0};
  for (int32_t s = 0; s < kSceneTokens; ++s) {
    int n = 0;
    for (uint32_t cam = 0; cam < c.n_cams; ++cam) n += vis[cam * kSceneTokens + s];
    ++seen_by[n];
  }
  std::printf("nuscenes6 tokens seen by 0..4 cameras: %d %d %d %d %d; per camera:", seen_by[0], seen_by[1],
              seen_by[2], seen_by[3], seen_by[4]);
  for (uint32_t cam = 0; cam < c.n_cams; ++cam) {
    int n = 0;
    for (int32_t s = 0; s < kSceneTokens; ++s) n += vis[cam * kSceneTokens + s];
    std::printf(" %d", n);
    EXPECT_GT(n, 60) << "camera " << cam;
    EXPECT_LT(n, 512) << "camera " << cam;
  }
  std::printf("\n");
  EXPECT_GT(seen_by[2], 20);  // overlaps between neighbouring cameras
  EXPECT_LT(seen_by[0], 40);  // blind spots: few
}

void check_schedule(const ModelConfig& c, const Rig& rig, int32_t tile, const char* what) {
  std::vector<uint8_t> vis(static_cast<size_t>(c.n_cams) * kSceneTokens);
  compute_token_visibility(c, rig, vis.data());
  std::vector<uint8_t> storage(decoder_tiles_bytes(c, tile) + 64);
  uint8_t* aligned = storage.data() + (64 - reinterpret_cast<uintptr_t>(storage.data()) % 64) % 64;
  DecoderTiles t;
  build_decoder_tiles(c, vis.data(), tile, aligned, &t);
  const int32_t T = 1 + kSceneTokens + static_cast<int32_t>(c.n_cams * cfg_np(c));
  ASSERT_EQ(t.n_tokens, T) << what;
  ASSERT_LE(t.n_tiles, decoder_tiles_capacity(c, tile)) << what;
  ASSERT_LE(t.max_tile, tile) << what;
  // scene_order is a permutation of 0..1023.
  std::vector<int> seen(kSceneTokens, 0);
  for (int32_t k = 0; k < kSceneTokens; ++k) {
    ASSERT_GE(t.scene_order[k], 0);
    ASSERT_LT(t.scene_order[k], kSceneTokens);
    ++seen[static_cast<size_t>(t.scene_order[k])];
  }
  for (int s : seen) ASSERT_EQ(s, 1) << what;
  // Tiles partition [0, T), CLS alone, the scene/view boundary and camera boundaries respected.
  ASSERT_EQ(t.start[0], 0);
  ASSERT_EQ(t.start[1], 1);
  ASSERT_EQ(t.start[t.n_tiles], T);
  for (int32_t i = 0; i < t.n_tiles; ++i) ASSERT_LT(t.start[i], t.start[i + 1]) << what;
  // The summary equals the dense mask's, and there is no mixed tile.
  std::vector<uint8_t> mask(static_cast<size_t>(T) * T), summary(static_cast<size_t>(t.n_tiles) * t.n_tiles);
  decoder_dense_mask(c, vis.data(), t.scene_order, mask.data());
  int64_t counts[3];
  ref::summarize_mask_tiles(mask.data(), T, t.start, t.n_tiles, t.start, t.n_tiles, summary.data(), counts);
  EXPECT_EQ(counts[ref::kTileMixed], 0) << what;
  EXPECT_EQ(0, std::memcmp(summary.data(), t.summary, summary.size())) << what;
  EXPECT_EQ(t.tiles[ref::kTileMixed], 0) << what;
  EXPECT_EQ(t.pairs[0] + t.pairs[1] + t.pairs[2], static_cast<int64_t>(T) * T) << what;
  int64_t allowed = 0;
  for (uint8_t m : mask) allowed += m;
  EXPECT_EQ(t.pairs[ref::kTileAll], allowed) << what;
  EXPECT_GT(t.pairs[ref::kTileNone], 0) << what;
}

TEST(DecoderTiles, EveryTileIsCleanOnNuscenesAndPerturbedRigs) {
  for (const char* name : {"tiny", "ecu"})
    for (int32_t tile : {64, 17, 1024})
      for (uint32_t seed = 0; seed < 3; ++seed) {
        char what[64];
        std::snprintf(what, sizeof what, "%s tile %d rig %u", name, tile, seed);
        check_schedule(preset(name), seed == 0 ? nuscenes6() : perturbed(seed), tile, what);
      }
}

// The decoder's reordering does not change attention: dense attention over the sequence in
// its natural order [CLS | scene raster | views] with the mask built straight from M equals
// the tiled kernel run in the internal order, rows mapped back.
TEST(DecoderTiles, InternalOrderGivesTheSameAttention) {
  const ModelConfig c = preset("tiny");
  const Rig rig = nuscenes6();
  std::vector<uint8_t> vis(static_cast<size_t>(c.n_cams) * kSceneTokens);
  compute_token_visibility(c, rig, vis.data());
  std::vector<uint8_t> storage(decoder_tiles_bytes(c, 64) + 64);
  uint8_t* aligned = storage.data() + (64 - reinterpret_cast<uintptr_t>(storage.data()) % 64) % 64;
  DecoderTiles t;
  build_decoder_tiles(c, vis.data(), 64, aligned, &t);
  const int32_t T = t.n_tokens, np = static_cast<int32_t>(cfg_np(c)), hd = 8;
  // Natural order: position of internal row a.
  std::vector<int32_t> natural(static_cast<size_t>(T));
  for (int32_t a = 0; a < T; ++a) natural[static_cast<size_t>(a)] = a >= 1 && a <= kSceneTokens ? 1 + t.scene_order[a - 1] : a;
  std::vector<uint8_t> mask(static_cast<size_t>(T) * T);
  auto group = [&](int32_t n) { return n == 0 ? -2 : n <= kSceneTokens ? -1 : (n - 1 - kSceneTokens) / np; };
  for (int32_t a = 0; a < T; ++a)
    for (int32_t b = 0; b < T; ++b) {
      const int ga = group(a), gb = group(b);
      bool ok = ga == -2 || gb == -2 || (ga == -1) == (gb == -1);
      if (!ok) ok = ga == -1 ? vis[static_cast<size_t>(gb) * kSceneTokens + (a - 1)] : vis[static_cast<size_t>(ga) * kSceneTokens + (b - 1)];
      mask[static_cast<size_t>(a) * T + b] = ok ? 1 : 0;
    }
  std::mt19937 rng(3);
  std::normal_distribution<float> nd;
  std::vector<float> q(static_cast<size_t>(T) * hd), k(q.size()), v(q.size());
  for (float& x : q) x = nd(rng);
  for (float& x : k) x = nd(rng);
  for (float& x : v) x = nd(rng);
  std::vector<float> want(q.size()), scores(static_cast<size_t>(T));
  ref::masked_attention_dense_f32(q.data(), hd, k.data(), hd, v.data(), hd, T, T, hd, 0.35f, mask.data(), T,
                                  scores.data(), want.data(), hd);
  std::vector<float> qi(q.size()), ki(q.size()), vi(q.size()), got(q.size());
  for (int32_t a = 0; a < T; ++a)
    for (int32_t d = 0; d < hd; ++d) {
      const size_t src = static_cast<size_t>(natural[static_cast<size_t>(a)]) * hd + d, dst = static_cast<size_t>(a) * hd + d;
      qi[dst] = q[src], ki[dst] = k[src], vi[dst] = v[src];
    }
  std::vector<float> scratch(ref::masked_attention_scratch_floats(t.max_tile, t.max_tile, hd));
  const ref::MaskTiles mt = t.mask_tiles();
  ref::masked_attention_tiled_f32(qi.data(), hd, ki.data(), hd, vi.data(), hd, hd, 0.35f, mt, 0, mt.n_qt,
                                  scratch.data(), got.data(), hd);
  float err = 0.0f;
  for (int32_t a = 0; a < T; ++a)
    for (int32_t d = 0; d < hd; ++d)
      err = std::fmax(err, std::fabs(got[static_cast<size_t>(a) * hd + d] -
                                     want[static_cast<size_t>(natural[static_cast<size_t>(a)]) * hd + d]));
  EXPECT_LT(err, 2e-5f);
}

}  // namespace
}  // namespace dtrt
