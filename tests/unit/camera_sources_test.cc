// Source specs (parse_camera_spec), the synthetic camera (pacing, stalls, formats, the
// same picture as render_synthetic_frames), and replay: a recorded .dtraw plays back
// byte-identical frames, a PPM directory plays as RGB24, bad dumps are clear errors.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "firmware/camera_registry.h"
#include "firmware/camera_source.h"
#include "firmware/camera_spec.h"
#include "firmware/frame_recorder.h"
#include "firmware/replay_source.h"
#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "firmware/synthetic_source.h"
#include "tests/unit/test_rig.h"

namespace dtrt {
namespace {

TEST(CameraSpec, ParsesEveryKindAndOption) {
  CameraSpec s;
  ASSERT_TRUE(parse_camera_spec("v4l2:/dev/video4,fmt=NV12,size=640x360,fps=30,buffers=6", &s).ok());
  EXPECT_STREQ(s.kind->name, "v4l2");
  EXPECT_STREQ(s.arg, "/dev/video4");
  EXPECT_TRUE(s.have_format);
  EXPECT_EQ(s.format, PixelFormat::kNV12);
  EXPECT_EQ(s.width, 640u);
  EXPECT_EQ(s.height, 360u);
  EXPECT_EQ(s.fps, 30u);
  EXPECT_EQ(s.buffers, 6u);
  ASSERT_TRUE(parse_camera_spec("synthetic", &s).ok());
  EXPECT_STREQ(s.kind->name, "synthetic");
  ASSERT_TRUE(parse_camera_spec("synthetic,stall_after=3,seed=9,fmt=YUYV", &s).ok());
  EXPECT_TRUE(s.have_stall);
  EXPECT_EQ(s.stall_after, 3u);
  EXPECT_EQ(s.seed, 9u);
  ASSERT_TRUE(parse_camera_spec("replay:/data/run1/CAM_FRONT.dtraw,loop=1,fps=12", &s).ok());
  EXPECT_STREQ(s.kind->name, "replay");
  EXPECT_TRUE(s.loop);
  ASSERT_TRUE(parse_camera_spec("libcamera:/base/platform/vimc.0/Sensor B", &s).ok());
  EXPECT_STREQ(s.arg, "/base/platform/vimc.0/Sensor B");

  const char* bad[] = {"", "v4l2", "v4l2:", "usb:/dev/video0", "synthetic:x", "v4l2:/dev/video0,fmt=MJPG",
                       "v4l2:/dev/video0,size=640", "v4l2:/dev/video0,fps=0", "v4l2:/dev/video0,buffers=1",
                       "v4l2:/dev/video0,loop=1", "v4l2:/dev/video0,stall_after=2", "synthetic,buffers=4",
                       "v4l2:/dev/video0,colour=red", "v4l2:/dev/video0,fps", "synthetic,fps=-3",
                       // Every number through the one strict parser (issue 15): no wrap, no prefix parse.
                       "v4l2:/dev/video0,size=4294967300x2", "v4l2:/dev/video0,size=640x360x", "v4l2:/dev/video0,size=x360",
                       "v4l2:/dev/video0,fps=1e3", "v4l2:/dev/video0,fps=30.5", "synthetic,seed=abc", "synthetic,seed=1e3",
                       "synthetic,stall_after=12abc", "replay:x.dtraw,loop=2", "v4l2:/dev/video0,buffers=+4"};
  for (const char* b : bad) {
    Status st = parse_camera_spec(b, &s);
    EXPECT_EQ(st.code, StatusCode::kInvalidArgument) << b;
    EXPECT_NE(std::strstr(st.message, "source \""), nullptr) << st.message;
  }
}

TEST(CameraRegistry, EveryKindIsOneRowThatParsesAndDescribesItself) {
  const std::string help = camera_sources_help();
  for (int i = 0; i < camera_source_kind_count(); ++i) {
    const CameraSourceKind& k = camera_source_kind(i);
    EXPECT_EQ(find_camera_source_kind(k.name), &k) << "names must be unique: " << k.name;
    EXPECT_NE(help.find(k.name), std::string::npos) << "usage text without " << k.name;
    EXPECT_NE(k.make, nullptr);
    const std::string spec = std::string(k.name) + (k.arg ? ":x" : "");
    CameraSpec s;
    ASSERT_TRUE(parse_camera_spec(spec.c_str(), &s).ok()) << spec;
    EXPECT_EQ(s.kind, &k);
  }
  EXPECT_EQ(find_camera_source_kind("usb"), nullptr);
  // A source is made by its row's make; making does not open anything.
  CameraSpec s;
  ASSERT_TRUE(parse_camera_spec("synthetic,size=88x32,seed=4", &s).ok());
  EXPECT_TRUE(spec_takes(s, "seed"));
  EXPECT_FALSE(spec_takes(s, "buffers"));
  CameraContext ctx;
  ctx.cam.width = 1600, ctx.cam.height = 900;
  ctx.model_w = 176, ctx.model_h = 64;
  std::unique_ptr<CameraSource> src;
  ASSERT_TRUE(make_camera_source(s, ctx, &src).ok());
  ASSERT_TRUE(src->open().ok());
  EXPECT_EQ(src->layout().width, 88u);
  EXPECT_EQ(src->layout().height, 32u);
}


TEST(SyntheticSource, RendersTheSceneOfRenderSyntheticFrames) {
  const Rig rig = nuscenes6();
  SyntheticOptions o;
  o.cam = rig.cams[0];
  o.width = 88, o.height = 32;
  o.seed = 5;
  SyntheticSource src(o);
  ASSERT_TRUE(src.open().ok());
  ASSERT_TRUE(src.start().ok());
  CameraFrame f;
  ASSERT_EQ(src.next_frame(0, &f, nullptr), FrameWait::kFrame);
  EXPECT_EQ(f.sequence, 0u);
  // Frame k is the scene of seed + k: compare with the float renderer, within 8-bit rounding.
  Rig one = rig;
  one.n_cams = 1;
  std::vector<float> ref(3 * 88 * 32);
  ASSERT_TRUE(render_synthetic_frames(one, 32, 88, 5, ref.data()).ok());
  const float mean[3] = {0.485f, 0.456f, 0.406f}, sd[3] = {0.229f, 0.224f, 0.225f};
  double worst = 0;
  for (int c = 0; c < 3; ++c)
    for (int i = 0; i < 88 * 32; ++i) {
      const double want = (ref[c * 88 * 32 + i] * sd[c] + mean[c]) * 255.0;
      worst = std::max(worst, std::fabs(f.image.plane[0][3 * i + c] - want));
    }
  EXPECT_LE(worst, 0.5 + 1e-6);
  src.release(f);
  ASSERT_EQ(src.next_frame(0, &f, nullptr), FrameWait::kFrame);
  EXPECT_EQ(f.sequence, 1u);
  src.release(f);
}

TEST(SyntheticSource, PacingStallsAndFormats) {
  const Rig rig = nuscenes6();
  SyntheticOptions o;
  o.cam = rig.cams[1];
  o.width = 32, o.height = 16;
  o.fps = 50;
  o.stall_after = 3;
  SyntheticSource src(o);
  ASSERT_TRUE(src.open().ok());
  ASSERT_TRUE(src.start().ok());
  CameraFrame f;
  uint64_t prev = 0;
  for (int k = 0; k < 3; ++k) {
    ASSERT_EQ(src.next_frame(monotonic_ns() + 100000000, &f, nullptr), FrameWait::kFrame);
    if (k) {
      EXPECT_EQ(f.timestamp_ns - prev, 20000000u);  // stamped on the 50 fps schedule
    }
    prev = f.timestamp_ns;
    src.release(f);
  }
  EXPECT_EQ(src.next_frame(0, &f, nullptr), FrameWait::kTimeout);  // stalled
  EXPECT_EQ(src.next_ready_ns(), UINT64_MAX);

  for (PixelFormat pf : {PixelFormat::kYUYV, PixelFormat::kUYVY, PixelFormat::kNV12, PixelFormat::kBGR24}) {
    SyntheticOptions p = o;
    p.fps = 0;
    p.stall_after = UINT64_MAX;
    p.have_format = true;
    p.format = pf;
    SyntheticSource s2(p);
    ASSERT_TRUE(s2.open().ok());
    ASSERT_TRUE(s2.start().ok());
    ASSERT_EQ(s2.next_frame(0, &f, nullptr), FrameWait::kFrame);
    EXPECT_EQ(s2.layout().format, pf);
    EXPECT_GE(f.image.bytes[0], image_plane_bytes(s2.layout(), 0));
    EXPECT_GE(f.image.bytes[1], image_plane_bytes(s2.layout(), 1));
  }
}

std::string temp_dir() {
  char t[] = "/tmp/dt-replay-XXXXXX";
  return mkdtemp(t);
}

TEST(Replay, RecordedDumpPlaysBackByteIdentical) {
  const std::string dir = temp_dir();
  const Rig rig = nuscenes6();
  for (PixelFormat pf : {PixelFormat::kNV12, PixelFormat::kRGB24}) {
    SyntheticOptions o;
    o.cam = rig.cams[2];
    o.width = 40, o.height = 20;
    o.have_format = true;
    o.format = pf;
    SyntheticSource src(o);
    ASSERT_TRUE(src.open().ok());
    ASSERT_TRUE(src.start().ok());
    FrameRecorder rec;
    const std::string path = dir + "/cam.dtraw";
    ASSERT_TRUE(rec.open(path.c_str(), src.layout()).ok());
    std::vector<std::vector<uint8_t>> frames;
    for (int k = 0; k < 4; ++k) {
      CameraFrame f;
      ASSERT_EQ(src.next_frame(0, &f, nullptr), FrameWait::kFrame);
      ASSERT_TRUE(rec.write(f).ok());
      std::vector<uint8_t> b(f.image.plane[0], f.image.plane[0] + f.image.bytes[0]);
      if (f.image.plane[1]) b.insert(b.end(), f.image.plane[1], f.image.plane[1] + f.image.bytes[1]);
      frames.push_back(b);
      src.release(f);
    }
    rec.close();
    ReplayOptions ro;
    std::snprintf(ro.path, sizeof ro.path, "%s", path.c_str());
    ReplaySource rp(ro);
    ASSERT_TRUE(rp.open().ok());
    EXPECT_EQ(rp.frame_count(), 4u);
    EXPECT_EQ(rp.layout().format, pf);
    ASSERT_TRUE(rp.start().ok());
    for (int k = 0; k < 4; ++k) {
      CameraFrame f;
      ASSERT_EQ(rp.next_frame(0, &f, nullptr), FrameWait::kFrame);
      std::vector<uint8_t> b(f.image.plane[0], f.image.plane[0] + f.image.bytes[0]);
      if (f.image.plane[1]) b.insert(b.end(), f.image.plane[1], f.image.plane[1] + f.image.bytes[1]);
      EXPECT_EQ(b, frames[static_cast<size_t>(k)]) << pixel_format_name(pf) << " frame " << k;
      rp.release(f);
    }
    CameraFrame f;
    EXPECT_EQ(rp.next_frame(0, &f, nullptr), FrameWait::kEnd);
    // loop=1 wraps around.
    ro.loop = true;
    ReplaySource lp(ro);
    ASSERT_TRUE(lp.open().ok());
    ASSERT_TRUE(lp.start().ok());
    for (int k = 0; k < 6; ++k) {
      ASSERT_EQ(lp.next_frame(0, &f, nullptr), FrameWait::kFrame);
      lp.release(f);  // frames are read into a few buffers: each given back, as frame sync does
    }
    EXPECT_EQ(f.sequence, 5u);
  }
  // A corrupt dump.
  FILE* fp = std::fopen((dir + "/bad.dtraw").c_str(), "wb");
  std::fwrite("DTRAW\0\0\0garbage-garbage-garbage-garbage-garbage-garbage-garbage-garbage", 1, 72, fp);
  std::fclose(fp);
  ReplayOptions bad;
  std::snprintf(bad.path, sizeof bad.path, "%s/bad.dtraw", dir.c_str());
  ReplaySource b(bad);
  Status st = b.open();
  EXPECT_FALSE(st.ok());
  EXPECT_NE(std::strstr(st.message, "raw dump"), nullptr) << st.message;
  std::system(("rm -rf " + dir).c_str());
}

TEST(Replay, PpmDirectoryPlaysAsRgb24InNameOrder) {
  const std::string dir = temp_dir();
  for (int k = 0; k < 3; ++k) {
    char name[64];
    std::snprintf(name, sizeof name, "/%03d.ppm", 2 - k);  // written in reverse order
    FILE* fp = std::fopen((dir + name).c_str(), "wb");
    std::fprintf(fp, "P6\n# a comment\n8 4\n255\n");
    for (int i = 0; i < 8 * 4 * 3; ++i) std::fputc((2 - k) * 10 + i % 3, fp);
    std::fclose(fp);
  }
  ReplayOptions ro;
  std::snprintf(ro.path, sizeof ro.path, "%s", dir.c_str());
  ReplaySource rp(ro);
  Status st = rp.open();
  ASSERT_TRUE(st.ok()) << st.message;
  EXPECT_EQ(rp.layout().format, PixelFormat::kRGB24);
  EXPECT_EQ(rp.layout().width, 8u);
  ASSERT_TRUE(rp.start().ok());
  for (int k = 0; k < 3; ++k) {
    CameraFrame f;
    ASSERT_EQ(rp.next_frame(0, &f, nullptr), FrameWait::kFrame);
    EXPECT_EQ(f.image.plane[0][0], k * 10);  // 000.ppm first
    EXPECT_EQ(f.image.plane[0][4], k * 10 + 1);
  }
  FILE* fp = std::fopen((dir + "/003.ppm").c_str(), "wb");
  std::fprintf(fp, "P6\n9 4\n255\n");
  for (int i = 0; i < 9 * 4 * 3; ++i) std::fputc(0, fp);
  std::fclose(fp);
  ReplaySource mixed(ro);
  st = mixed.open();
  EXPECT_FALSE(st.ok());
  EXPECT_NE(std::strstr(st.message, "9x4"), nullptr) << st.message;
  std::system(("rm -rf " + dir).c_str());
}

}  // namespace
}  // namespace dtrt
