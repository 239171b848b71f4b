// Tokenizer::run(camera_valid): a camera whose bit is clear is dropped from the spatial
// cross-attention for that frame (frame sync, docs/cameras.md). Tested by what that must
// imply: the tokens no longer depend on that camera's image at all, they do differ from
// the all-valid tokens, and with every bit set they equal the default run() bit for bit.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "host/model_writer.h"
#include "host/seeded_init.h"
#include "host/host_runtime.h"

namespace dtrt {
namespace {

struct Rt {
  HostModel model;
  Rig rig;
  HostPipeline ht;
  std::vector<float> frames;
};

void make(Rt* s) {
  ModelConfig cfg;
  ASSERT_TRUE(preset_config("tiny", &cfg));
  std::vector<ModelTensor> ts;
  for (const NamedTensor& t : make_seeded_weights(cfg, 5)) ts.push_back(to_model_tensor(t));
  ASSERT_TRUE(model_from_tensors(cfg, ts, &s->model).ok());
  ASSERT_TRUE(load_rig_file("firmware/rigs/nuscenes6.json", &s->rig).ok());
  const Status st = make_pipeline(s->model.file, s->rig, PipelineOptions(), &s->ht);
  ASSERT_TRUE(st.ok()) << st.message;
  s->frames.resize(static_cast<size_t>(s->ht.pipe->input().numel()));
  ASSERT_TRUE(render_synthetic_frames(s->rig, cfg.img_h, cfg.img_w, 21, s->frames.data()).ok());
}

std::vector<float> run(Rt* s, const std::vector<float>& frames, uint32_t valid) {
  std::memcpy(s->ht.pipe->input().data, frames.data(), frames.size() * sizeof(float));
  const Status st = valid == 0xffffffffu ? s->ht.pipe->run() : s->ht.pipe->run(valid);
  EXPECT_TRUE(st.ok()) << st.message;
  const TensorView t = s->ht.pipe->scene_tokens();
  return std::vector<float>(t.f32(), t.f32() + t.numel());
}

TEST(CameraValid, InvalidCameraNoLongerInfluencesTokens) {
  Rt s;
  make(&s);
  const int64_t per_cam = static_cast<int64_t>(s.frames.size()) / 6;
  const uint32_t all = 0x3f, without2 = all & ~(1u << 2);
  const std::vector<float> base = run(&s, s.frames, 0xffffffffu);
  EXPECT_EQ(base, run(&s, s.frames, all)) << "all six bits set must equal the default run()";

  // Scramble camera 2's image.
  std::vector<float> other = s.frames;
  for (int64_t i = 0; i < per_cam; ++i) other[2 * per_cam + i] = -other[2 * per_cam + i] + 0.3f;
  const std::vector<float> drop_a = run(&s, s.frames, without2);
  const std::vector<float> drop_b = run(&s, other, without2);
  EXPECT_EQ(drop_a, drop_b) << "with camera 2 invalid its image must not matter";
  EXPECT_NE(drop_a, base) << "dropping a camera must change the tokens";
  // ...while with camera 2 valid the scrambled image does change them.
  EXPECT_NE(run(&s, other, all), base);
}

TEST(CameraValid, NoCameraValidStillRunsAndGivesFiniteTokens) {
  Rt s;
  make(&s);
  const std::vector<float> none = run(&s, s.frames, 0);
  for (float v : none) ASSERT_TRUE(std::isfinite(v));
  // With no camera the BEV depends on the learned queries only: any images give the same.
  std::vector<float> other(s.frames.size(), 0.25f);
  EXPECT_EQ(none, run(&s, other, 0));
}

}  // namespace
}  // namespace dtrt
