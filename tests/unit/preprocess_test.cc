// Preprocessing kernel (runtime/kernels/ref/preprocess.h): the resize/crop policy, the
// intrinsics adjustment (projected points), known colour values, the scalar reference
// against the SIMD kernel on random and edge-case frames, frames that end at an
// unreadable page, short frames. The comparison with OpenCV is tests/camera/test_preprocess_opencv.py.
#include "runtime/kernels/ref/preprocess.h"

#include <gtest/gtest.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "host/rig_file.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {
namespace {

struct Frame {
  ImageLayout layout;
  std::vector<uint8_t> bytes[2];
  ImageRef ref() const {
    ImageRef r;
    for (int p = 0; p < 2; ++p) r.plane[p] = bytes[p].empty() ? nullptr : bytes[p].data(), r.bytes[p] = bytes[p].size();
    return r;
  }
};

Frame random_frame(PixelFormat f, uint32_t w, uint32_t h, uint32_t pad, std::mt19937* rng) {
  Frame fr;
  fr.layout.format = f;
  fr.layout.width = w, fr.layout.height = h;
  const uint32_t bpp = f == PixelFormat::kNV12 ? 1 : (f == PixelFormat::kRGB24 || f == PixelFormat::kBGR24) ? 3 : 2;
  fr.layout.stride[0] = w * bpp + pad;
  if (f == PixelFormat::kNV12) fr.layout.stride[1] = w + pad;
  for (int p = 0; p < image_plane_count(fr.layout); ++p) {
    fr.bytes[p].resize(image_plane_bytes(fr.layout, p));
    for (auto& b : fr.bytes[p]) b = static_cast<uint8_t>((*rng)() & 0xff);
  }
  return fr;
}

// Every kernel set this CPU runs except the scalar one (each has its preprocess_rows).
std::vector<const char*> fast_set_names() {
  const kern::KernelSet* sets[kern::kMaxKernelSets];
  const int n = kern::available_kernels(sets, kern::kMaxKernelSets);
  std::vector<const char*> names;
  for (int i = 0; i < n; ++i)
    if (sets[i] != kern::scalar_kernels()) names.push_back(sets[i]->name);
  return names;
}

struct Planned {
  std::vector<uint8_t> mem;
  PreprocessPlan plan;
};

Planned make_plan(const ImageLayout& l, uint32_t out_w, uint32_t out_h, const char* impl) {
  Planned p;
  ResizeCrop g;
  Status st = plan_resize_crop(l.width, l.height, out_w, out_h, &g);
  EXPECT_TRUE(st.ok()) << st.message;
  p.mem.resize(preprocess_plan_bytes(out_w, out_h));
  st = preprocess_plan(l, g, Normalization(), impl, p.mem.data(), p.mem.size(), &p.plan);
  EXPECT_TRUE(st.ok()) << st.message;
  return p;
}

std::vector<float> run(const Frame& fr, uint32_t out_w, uint32_t out_h, const char* impl) {
  Planned p = make_plan(fr.layout, out_w, out_h, impl);
  std::vector<float> out(3u * out_w * out_h, -99.0f);
  Status st = preprocess_image(p.plan, fr.ref(), out.data());
  EXPECT_TRUE(st.ok()) << st.message;
  return out;
}

TEST(PreprocessGeometry, NuscenesPolicy) {
  ResizeCrop g;
  ASSERT_TRUE(plan_resize_crop(1600, 900, 704, 256, &g).ok());
  EXPECT_EQ(g.resized_w, 704u);
  EXPECT_EQ(g.resized_h, 396u);
  EXPECT_EQ(g.crop_x, 0u);
  EXPECT_EQ(g.crop_y, 140u);
  ASSERT_TRUE(plan_resize_crop(640, 360, 176, 64, &g).ok());  // vivid's default size → tiny
  EXPECT_EQ(g.resized_w, 176u);
  EXPECT_EQ(g.resized_h, 99u);
  EXPECT_EQ(g.crop_y, 35u);
  ASSERT_TRUE(plan_resize_crop(704, 256, 704, 256, &g).ok());  // same size: identity
  EXPECT_EQ(g.resized_w, 704u);
  EXPECT_EQ(g.resized_h, 256u);
  EXPECT_EQ(g.crop_x + g.crop_y, 0u);
  ASSERT_TRUE(plan_resize_crop(2000, 500, 704, 256, &g).ok());  // wider than the output: centred in x
  EXPECT_EQ(g.resized_h, 256u);
  EXPECT_EQ(g.resized_w, 1024u);
  EXPECT_EQ(g.crop_x, 160u);
  EXPECT_EQ(g.crop_y, 0u);
  EXPECT_FALSE(plan_resize_crop(0, 900, 704, 256, &g).ok());
  ResizeCrop bad = g;
  bad.crop_x = 400;  // 400 + 704 > 1024
  EXPECT_FALSE(validate_resize_crop(bad).ok());
}

// The native nuScenes rig resized and cropped by the policy is exactly the 704×256 rig
// the model ships with (tools/make_rig_nuscenes6.py applies the same 0.44 / 140).
TEST(PreprocessGeometry, NativeNuscenesRigMapsToTheModelRig) {
  Rig native, model;
  ASSERT_TRUE(load_rig_file("firmware/rigs/nuscenes6_native.json", &native).ok());
  ASSERT_TRUE(load_rig_file("firmware/rigs/nuscenes6.json", &model).ok());
  ASSERT_EQ(native.n_cams, model.n_cams);
  for (uint32_t c = 0; c < native.n_cams; ++c) {
    ResizeCrop g;
    ASSERT_TRUE(plan_resize_crop(native.cams[c].width, native.cams[c].height, 704, 256, &g).ok());
    double K[9];
    resize_crop_intrinsics(g, native.cams[c].K, K);
    for (int i = 0; i < 9; ++i) EXPECT_NEAR(K[i], model.cams[c].K[i], 1e-9 * (1 + std::fabs(K[i]))) << c << " " << i;
  }
}

// Points in the camera frame projected with the source K and then moved by the resize
// and crop land where the adjusted K projects them.
TEST(PreprocessGeometry, IntrinsicsProjectKnownPoints) {
  const double Ks[9] = {1266.4, 0.0, 816.3, 0.0, 1266.4, 491.5, 0.0, 0.0, 1.0};
  const uint32_t sizes[][4] = {{1600, 900, 704, 256}, {640, 360, 176, 64}, {1920, 1080, 704, 256}, {2000, 500, 704, 256}};
  for (const auto& s : sizes) {
    ResizeCrop g;
    ASSERT_TRUE(plan_resize_crop(s[0], s[1], s[2], s[3], &g).ok());
    double Ko[9];
    resize_crop_intrinsics(g, Ks, Ko);
    const double sx = static_cast<double>(g.resized_w) / g.src_w, sy = static_cast<double>(g.resized_h) / g.src_h;
    const double pts[][3] = {{0, 0, 10}, {3, -1, 7}, {-5, 2, 30}, {0.5, 1.5, 2}};
    for (const auto& P : pts) {
      const double us = (Ks[0] * P[0] + Ks[1] * P[1] + Ks[2] * P[2]) / P[2];
      const double vs = (Ks[4] * P[1] + Ks[5] * P[2]) / P[2];
      const double uo = (Ko[0] * P[0] + Ko[1] * P[1] + Ko[2] * P[2]) / P[2];
      const double vo = (Ko[4] * P[1] + Ko[5] * P[2]) / P[2];
      EXPECT_NEAR(uo, us * sx - g.crop_x, 1e-9);
      EXPECT_NEAR(vo, vs * sy - g.crop_y, 1e-9);
    }
  }
}

// The same through the pixels: a bright Gaussian spot rendered around the source
// projection of a 3D point comes out of the kernel centred on the adjusted projection.
TEST(PreprocessGeometry, SpotLandsWhereTheAdjustedKProjects) {
  const uint32_t W = 640, H = 360, ow = 176, oh = 64;
  const double Ks[9] = {500.0, 0.0, 321.0, 0.0, 500.0, 181.0, 0.0, 0.0, 1.0};
  ResizeCrop g;
  ASSERT_TRUE(plan_resize_crop(W, H, ow, oh, &g).ok());
  double Ko[9];
  resize_crop_intrinsics(g, Ks, Ko);
  const double pts[][3] = {{0.3, 0.4, 10}, {-4.0, 1.0, 12}, {2.5, 0.9, 6}};
  for (const auto& P : pts) {
    const double us = (Ks[0] * P[0] + Ks[2] * P[2]) / P[2], vs = (Ks[4] * P[1] + Ks[5] * P[2]) / P[2];
    Frame fr;
    fr.layout.format = PixelFormat::kRGB24;
    fr.layout.width = W, fr.layout.height = H, fr.layout.stride[0] = 3 * W;
    fr.bytes[0].assign(3u * W * H, 0);
    const double sigma = 8.0;  // source pixels
    for (uint32_t y = 0; y < H; ++y)
      for (uint32_t x = 0; x < W; ++x) {
        const double dx = x + 0.5 - us, dy = y + 0.5 - vs;
        const double val = 250.0 * std::exp(-(dx * dx + dy * dy) / (2 * sigma * sigma));
        for (int c = 0; c < 3; ++c) fr.bytes[0][(y * W + x) * 3 + c] = static_cast<uint8_t>(std::lround(val));
      }
    std::vector<float> out = run(fr, ow, oh, "scalar");
    // Centroid of the red channel above the background (pixel centres at u + 0.5).
    const float bg = -0.485f / 0.229f;
    double sw = 0, su = 0, sv = 0;
    for (uint32_t v = 0; v < oh; ++v)
      for (uint32_t u = 0; u < ow; ++u) {
        const double a = out[v * ow + u] - bg;
        sw += a, su += a * (u + 0.5), sv += a * (v + 0.5);
      }
    const double uo = (Ko[0] * P[0] + Ko[2] * P[2]) / P[2], vo = (Ko[4] * P[1] + Ko[5] * P[2]) / P[2];
    ASSERT_GT(sw, 0);
    EXPECT_NEAR(su / sw, uo, 0.05) << "point " << P[0] << "," << P[1] << "," << P[2];
    EXPECT_NEAR(sv / sw, vo, 0.05);
  }
}

TEST(Preprocess, KnownColours) {
  // YUYV 8×2, left half limited-range white (Y 235), right half black (Y 16), no chroma.
  Frame fr;
  fr.layout.format = PixelFormat::kYUYV;
  fr.layout.width = 8, fr.layout.height = 2, fr.layout.stride[0] = 16;
  fr.bytes[0].resize(32);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 8; ++x) {
      fr.bytes[0][y * 16 + 2 * x] = x < 4 ? 235 : 16;
      fr.bytes[0][y * 16 + 2 * x + 1] = 128;
    }
  std::vector<float> out = run(fr, 8, 2, "scalar");
  const float mean[3] = {0.485f, 0.456f, 0.406f}, sd[3] = {0.229f, 0.224f, 0.225f};
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(out[c * 16 + 0], (235 - 16) * 1.16400337f / 255.0f / sd[c] - mean[c] / sd[c], 1e-4) << c;
    EXPECT_NEAR(out[c * 16 + 7], -mean[c] / sd[c], 1e-6) << c;
  }
  // RGB24 at the output size is the identity resize: out = (x/255 − mean)/std exactly.
  std::mt19937 rng(5);
  Frame rgb = random_frame(PixelFormat::kRGB24, 12, 6, 0, &rng);
  out = run(rgb, 12, 6, "scalar");
  for (int v = 0; v < 6; ++v)
    for (int u = 0; u < 12; ++u)
      for (int c = 0; c < 3; ++c) {
        const float x = rgb.bytes[0][(v * 12 + u) * 3 + c];
        EXPECT_NEAR(out[(c * 6 + v) * 12 + u], (x / 255.0f - mean[c]) / sd[c], 2e-6);
      }
  // BGR24 is RGB24 with the bytes of each pixel reversed.
  Frame bgr = rgb;
  bgr.layout.format = PixelFormat::kBGR24;
  for (size_t i = 0; i < bgr.bytes[0].size(); i += 3) std::swap(bgr.bytes[0][i], bgr.bytes[0][i + 2]);
  EXPECT_EQ(run(bgr, 12, 6, "scalar"), out);
}

// NV12 and YUYV carrying the same picture (chroma constant over each 2×2 block) agree.
TEST(Preprocess, Nv12MatchesYuyvOnTheSamePicture) {
  std::mt19937 rng(9);
  const uint32_t W = 20, H = 10;
  Frame nv = random_frame(PixelFormat::kNV12, W, H, 4, &rng);
  Frame yu;
  yu.layout.format = PixelFormat::kYUYV;
  yu.layout.width = W, yu.layout.height = H, yu.layout.stride[0] = 2 * W;
  yu.bytes[0].resize(2u * W * H);
  for (uint32_t y = 0; y < H; ++y)
    for (uint32_t x = 0; x < W; ++x) {
      yu.bytes[0][y * 2 * W + 2 * x] = nv.bytes[0][y * nv.layout.stride[0] + x];
      const uint8_t* uv = &nv.bytes[1][(y / 2) * nv.layout.stride[1] + 2 * (x / 2)];
      yu.bytes[0][y * 2 * W + 2 * x + 1] = x % 2 == 0 ? uv[0] : uv[1];
    }
  EXPECT_EQ(run(nv, 14, 6, "scalar"), run(yu, 14, 6, "scalar"));
}

double max_diff(const std::vector<float>& a, const std::vector<float>& b) {
  double m = 0;
  for (size_t i = 0; i < a.size(); ++i) m = std::max(m, static_cast<double>(std::fabs(a[i] - b[i])));
  return m;
}

TEST(Preprocess, SimdMatchesScalar) {
  const std::vector<const char*> fast = fast_set_names();
  if (fast.empty()) GTEST_SKIP() << "no SIMD kernel set on this CPU";
  std::mt19937 rng(1234);
  const PixelFormat fmts[] = {PixelFormat::kYUYV, PixelFormat::kUYVY, PixelFormat::kNV12, PixelFormat::kRGB24,
                              PixelFormat::kBGR24};
  // {src w, src h, out w, out h, stride padding}: downscale with crop, odd output widths
  // (SIMD tail), upscale, identity, the nuScenes and tiny sizes.
  const uint32_t cases[][5] = {{640, 360, 176, 64, 0}, {1600, 900, 704, 256, 64}, {64, 36, 37, 13, 3},
                               {16, 8, 50, 21, 0},     {176, 64, 176, 64, 0},      {4, 2, 9, 5, 0},
                               {720, 480, 704, 256, 8}};
  for (PixelFormat f : fmts)
    for (const auto& c : cases) {
      Frame fr = random_frame(f, c[0], c[1], c[4], &rng);
      for (YuvMatrix m : {YuvMatrix::kBt601Limited, YuvMatrix::kBt709Full})
        for (const char* set : fast) {
          fr.layout.matrix = m;
          const auto a = run(fr, c[2], c[3], "scalar"), b = run(fr, c[2], c[3], set);
          EXPECT_LT(max_diff(a, b), 1e-4) << pixel_format_name(f) << " " << c[0] << "x" << c[1] << " -> " << c[2]
                                          << "x" << c[3] << " kernels " << set;
        }
    }
}

// A frame that ends exactly at an unreadable page: neither kernel may read past the last
// byte the layout needs (a V4L2 buffer can end right there).
TEST(Preprocess, NoReadPastTheFrame) {
  const long page = sysconf(_SC_PAGESIZE);
  const PixelFormat fmts[] = {PixelFormat::kYUYV, PixelFormat::kUYVY, PixelFormat::kNV12, PixelFormat::kRGB24};
  for (PixelFormat f : fmts) {
    std::mt19937 rng(3);
    Frame fr = random_frame(f, 38, 6, 0, &rng);  // 38: the last SIMD block is a tail
    ImageRef ref;
    std::vector<std::pair<void*, size_t>> maps;
    for (int p = 0; p < image_plane_count(fr.layout); ++p) {
      const size_t n = fr.bytes[p].size();
      const size_t span = (n + static_cast<size_t>(page) - 1) / static_cast<size_t>(page) * static_cast<size_t>(page);
      void* m = mmap(nullptr, span + static_cast<size_t>(page), PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
      ASSERT_NE(m, MAP_FAILED);
      ASSERT_EQ(mprotect(static_cast<uint8_t*>(m) + span, static_cast<size_t>(page), PROT_NONE), 0);
      uint8_t* at = static_cast<uint8_t*>(m) + span - n;
      std::memcpy(at, fr.bytes[p].data(), n);
      ref.plane[p] = at, ref.bytes[p] = n;
      maps.emplace_back(m, span + static_cast<size_t>(page));
    }
    std::vector<const char*> sets = fast_set_names();
    sets.insert(sets.begin(), "scalar");
    for (const char* impl : sets) {
      for (uint32_t ow : {38u, 17u, 80u}) {
        Planned pl = make_plan(fr.layout, ow, 6, impl);
        std::vector<float> out(3u * ow * 6);
        EXPECT_TRUE(preprocess_image(pl.plan, ref, out.data()).ok());
        EXPECT_EQ(out, run(fr, ow, 6, impl));
      }
    }
    for (const auto& m : maps) munmap(m.first, m.second);
  }
}

TEST(Preprocess, ShortFramesAndBadLayoutsAreErrors) {
  std::mt19937 rng(2);
  Frame fr = random_frame(PixelFormat::kNV12, 32, 16, 0, &rng);
  Planned p = make_plan(fr.layout, 16, 8, "scalar");
  std::vector<float> out(3 * 16 * 8, 7.0f);
  ImageRef r = fr.ref();
  r.bytes[1] -= 1;
  Status st = preprocess_image(p.plan, r, out.data());
  EXPECT_EQ(st.code, StatusCode::kInvalidArgument);
  EXPECT_NE(std::strstr(st.message, "short frame"), nullptr) << st.message;
  EXPECT_EQ(out[0], 7.0f);  // nothing written
  r = fr.ref();
  r.plane[1] = nullptr;
  EXPECT_FALSE(preprocess_image(p.plan, r, out.data()).ok());

  ImageLayout l;
  l.format = PixelFormat::kYUYV;
  l.width = 33, l.height = 16, l.stride[0] = 66;
  EXPECT_FALSE(validate_image_layout(l).ok());  // odd width
  l.width = 32, l.stride[0] = 63;
  EXPECT_FALSE(validate_image_layout(l).ok());  // stride below the row
  l.stride[0] = 64;
  EXPECT_TRUE(validate_image_layout(l).ok());
  l.format = static_cast<PixelFormat>(17);
  EXPECT_FALSE(validate_image_layout(l).ok());

  ResizeCrop g;
  ASSERT_TRUE(plan_resize_crop(64, 32, 16, 8, &g).ok());  // for 64×32, frames are 32×16
  std::vector<uint8_t> mem(preprocess_plan_bytes(16, 8));
  PreprocessPlan plan;
  EXPECT_FALSE(preprocess_plan(fr.layout, g, Normalization(), "scalar", mem.data(), mem.size(), &plan).ok());
  ASSERT_TRUE(plan_resize_crop(32, 16, 16, 8, &g).ok());
  EXPECT_FALSE(preprocess_plan(fr.layout, g, Normalization(), "scalar", mem.data(), mem.size() - 65, &plan).ok());
  EXPECT_TRUE(preprocess_plan(fr.layout, g, Normalization(), "scalar", mem.data(), mem.size(), &plan).ok());
}

// Each validation of a layout, a resize/crop and a plan, with its exact message: a camera
// chain set up wrongly is refused for the right reason, before any frame (the checks the
// test above only asserts to fail).
TEST(Preprocess, EveryValidationGivesItsOwnMessage) {
  auto layout_msg = [](PixelFormat f, uint32_t w, uint32_t h, uint32_t s0, uint32_t s1, uint32_t matrix = 0) {
    ImageLayout l;
    l.format = f, l.width = w, l.height = h, l.stride[0] = s0, l.stride[1] = s1;
    l.matrix = static_cast<YuvMatrix>(matrix);
    return std::string(validate_image_layout(l).message);
  };
  EXPECT_EQ(layout_msg(PixelFormat::kYUYV, 32, 16, 64, 0, 4), "invalid argument: image layout: unknown YUV matrix 4");
  for (const auto& [w, h] : {std::pair<uint32_t, uint32_t>{2, 16}, {32, 1}, {16386, 16}, {32, 16385}})
    EXPECT_EQ(layout_msg(PixelFormat::kRGB24, w, h, 3 * w, 0),
              "invalid argument: image layout: " + std::to_string(w) + "x" + std::to_string(h) +
                  " outside 4x2..16384x16384");
  EXPECT_EQ(layout_msg(PixelFormat::kNV12, 32, 15, 32, 32), "invalid argument: image layout: NV12 needs an even size, got 32x15");
  EXPECT_EQ(layout_msg(PixelFormat::kUYVY, 31, 16, 64, 0), "invalid argument: image layout: UYVY needs an even size, got 31x16");
  EXPECT_EQ(layout_msg(PixelFormat::kYUYV, 32, 15, 64, 0), "") << "packed 4:2:2 may have an odd height";
  EXPECT_EQ(layout_msg(PixelFormat::kNV12, 32, 16, 32, 31),
            "invalid argument: image layout: NV12 32x16 plane 1 stride 31 < row of 32 bytes");
  EXPECT_EQ(layout_msg(PixelFormat::kBGR24, 32, 16, 95, 0),
            "invalid argument: image layout: BGR24 32x16 plane 0 stride 95 < row of 96 bytes");
  for (uint32_t m = 0; m < 4; ++m) EXPECT_EQ(layout_msg(PixelFormat::kYUYV, 32, 16, 64, 0, m), "") << m;
  EXPECT_STREQ(pixel_format_name(static_cast<PixelFormat>(9)), "unknown");
  ImageLayout nv12;
  nv12.format = PixelFormat::kNV12, nv12.width = 32, nv12.height = 16, nv12.stride[0] = nv12.stride[1] = 40;
  EXPECT_EQ(image_plane_bytes(nv12, 1), 40u * 7 + 32) << "UV plane: 8 rows";
  EXPECT_EQ(image_plane_bytes(nv12, 2), 0u);
  EXPECT_EQ(image_plane_bytes(nv12, -1), 0u);

  ResizeCrop g;
  g.src_w = 64, g.src_h = 32, g.resized_w = 32, g.resized_h = 16, g.out_w = 16, g.out_h = 8;
  EXPECT_EQ(std::string(validate_resize_crop(g).message), "");
  const std::string sizes = "invalid argument: resize/crop: sizes must be in 1..16384 (src ";
  ResizeCrop b = g;
  b.resized_h = 0;
  EXPECT_EQ(std::string(validate_resize_crop(b).message), sizes + "64x32, resized 32x0, out 16x8)");
  b = g;
  b.src_w = 16385;
  EXPECT_EQ(std::string(validate_resize_crop(b).message), sizes + "16385x32, resized 32x16, out 16x8)");
  b = g;
  b.crop_x = 17;
  EXPECT_EQ(std::string(validate_resize_crop(b).message),
            "invalid argument: resize/crop: window 16x8 at (17, 0) outside the resized 32x16");
  b = g;
  b.crop_y = 9;
  EXPECT_EQ(std::string(validate_resize_crop(b).message),
            "invalid argument: resize/crop: window 16x8 at (0, 9) outside the resized 32x16");

  EXPECT_STREQ(plan_resize_crop(64, 32, 16, 8, nullptr).message, "invalid argument: plan_resize_crop: null output");
  EXPECT_STREQ(plan_resize_crop(64, 32, 16385, 8, &b).message,
               "invalid argument: plan_resize_crop: sizes 64x32 -> 16385x8 out of range");
  EXPECT_STREQ(plan_resize_crop(64, 0, 16, 8, &b).message, "invalid argument: plan_resize_crop: sizes 64x0 -> 16x8 out of range");
  // Sizes in range whose covering resize is not: 16384x1 covering 16x16 would be 262144 wide.
  EXPECT_STREQ(plan_resize_crop(16384, 1, 16, 16, &b).message,
               "invalid argument: resize/crop: sizes must be in 1..16384 (src 16384x1, resized 262144x16, out 16x16)");

  ImageLayout l;
  l.format = PixelFormat::kRGB24, l.width = 64, l.height = 32, l.stride[0] = 192;
  std::vector<uint8_t> mem(preprocess_plan_bytes(16, 8));
  PreprocessPlan plan;
  EXPECT_STREQ(preprocess_plan(l, g, Normalization(), "scalar", nullptr, mem.size(), &plan).message,
               "invalid argument: preprocess_plan: null argument");
  EXPECT_STREQ(preprocess_plan(l, g, Normalization(), "scalar", mem.data(), mem.size(), nullptr).message,
               "invalid argument: preprocess_plan: null argument");
  ImageLayout bad = l;
  bad.stride[0] = 10;
  EXPECT_NE(std::strstr(preprocess_plan(bad, g, Normalization(), "scalar", mem.data(), mem.size(), &plan).message,
                        "stride 10 < row of 192"), nullptr);
  b = g;
  b.crop_x = 20;
  EXPECT_NE(std::strstr(preprocess_plan(l, b, Normalization(), "scalar", mem.data(), mem.size(), &plan).message,
                        "window 16x8 at (20, 0)"), nullptr);
  b = g;
  b.src_h = 30;
  EXPECT_STREQ(preprocess_plan(l, b, Normalization(), "scalar", mem.data(), mem.size(), &plan).message,
               "invalid argument: preprocess_plan: geometry is for 64x30, frames are 64x32");
  for (int c = 0; c < 3; ++c) {
    Normalization n;
    n.std[c] = c == 0 ? 0.0f : c == 1 ? INFINITY : 0.5f;
    if (c == 2) n.mean[c] = NAN;
    const std::string m = preprocess_plan(l, g, n, "scalar", mem.data(), mem.size(), &plan).message;
    EXPECT_EQ(m.rfind("invalid argument: preprocess_plan: channel " + std::to_string(c) + " mean/std ", 0), 0u) << m;
  }
  EXPECT_STREQ(preprocess_plan(l, g, Normalization(), "no-such-set", mem.data(), mem.size(), &plan).message,
               "unsupported: preprocess_plan: kernel set 'no-such-set' is not built in or this CPU cannot run it");
  // Every YUV matrix plans (its coefficient table), and the default kernel set is the active one.
  for (uint32_t m = 0; m < 4; ++m) {
    ImageLayout y;
    y.format = PixelFormat::kYUYV, y.width = 64, y.height = 32, y.stride[0] = 128, y.matrix = static_cast<YuvMatrix>(m);
    ASSERT_TRUE(preprocess_plan(y, g, Normalization(), nullptr, mem.data(), mem.size(), &plan).ok()) << m;
    EXPECT_EQ(plan.kernels, &kern::kernels());
  }
  std::vector<float> out(3 * 16 * 8);
  EXPECT_STREQ(preprocess_image(PreprocessPlan(), ImageRef(), out.data()).message,
               "invalid argument: preprocess_image: null output or unplanned");
  EXPECT_STREQ(preprocess_image(plan, ImageRef(), nullptr).message,
               "invalid argument: preprocess_image: null output or unplanned");
}

}  // namespace
}  // namespace dtrt
