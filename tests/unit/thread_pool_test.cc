// The host thread pool (host/thread_pool.h) and the graphs on it: every task runs exactly
// once, worker ids stay in range and are never used by two tasks at once, and a pooled
// tokenizer gives bit-identical scene tokens to a single-threaded one (tasks own disjoint
// rows), in fp32 and int8; so does the full mode's decoder and heads (row chunks, heads,
// cameras), for every output.
#include <gtest/gtest.h>

#include <atomic>
#include <cstring>
#include <vector>

#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "quant/convert.h"
#include "quant/quantize.h"
#include "host/seeded_init.h"
#include "host/host_runtime.h"
#include "host/thread_pool.h"

namespace dtrt {
namespace {

struct Count {
  std::vector<std::atomic<int>> hits;
  std::atomic<int> in_use[kMaxWorkers];
  std::atomic<int> bad{0};
  explicit Count(int n) : hits(n) {
    for (auto& h : hits) h = 0;
    for (auto& u : in_use) u = 0;
  }
};

TEST(ThreadPool, EveryTaskOnceWorkersExclusive) {
  for (int threads : {1, 2, 3, 5}) {
    ThreadPool pool(threads);
    for (int n : {0, 1, 7, 100, 1000}) {
      Count c(n);
      pool.run(n, [](void* arg, int t, int w) {
        Count* k = static_cast<Count*>(arg);
        if (w < 0 || w >= kMaxWorkers || k->in_use[w].fetch_add(1) != 0) ++k->bad;
        ++k->hits[t];
        for (volatile int spin = 0; spin < 200; ++spin) {
        }
        k->in_use[w].fetch_sub(1);
      }, &c);
      for (int t = 0; t < n; ++t) ASSERT_EQ(c.hits[t].load(), 1) << threads << " threads, task " << t;
      ASSERT_EQ(c.bad.load(), 0);
    }
  }
}

std::vector<float> tokens(const ModelFile& m, const Rig& rig, const float* frame, const Parallel* par) {
  PipelineOptions o;
  o.parallel = par;
  HostPipeline ht;
  EXPECT_TRUE(make_pipeline(m, rig, o, &ht).ok());
  std::memcpy(ht.pipe->input().data, frame, ht.pipe->input().nbytes());
  EXPECT_TRUE(ht.pipe->run().ok());
  const TensorView t = ht.pipe->scene_tokens();
  return std::vector<float>(t.f32(), t.f32() + t.numel());
}

// Every decoder output of one full-mode frame, one after another.
std::vector<float> full_outputs(const ModelFile& m, const Rig& rig, const float* frame, const Parallel* par) {
  PipelineOptions o;
  o.mode = RunMode::kFull;
  o.parallel = par;
  HostPipeline ht;
  const Status st = make_pipeline(m, rig, o, &ht);
  EXPECT_TRUE(st.ok()) << st.message;
  if (!st.ok()) return {};
  std::memcpy(ht.pipe->input().data, frame, ht.pipe->input().nbytes());
  EXPECT_TRUE(ht.pipe->run().ok());
  std::vector<float> all;
  for (int i = 0; i < Decoder::kNumOutputs; ++i) {
    const TensorView t = ht.pipe->decoder().output(i);
    all.insert(all.end(), t.f32(), t.f32() + t.numel());
  }
  return all;
}

// The seeded tiny model (decoder included) in precision d, min-max calibrated at ±4.
struct QuantModel {
  AlignedBytes al;
  ModelFile mf;
};
void quantized_tiny(const ModelConfig& cfg, const std::vector<ModelTensor>& f32, DType d, QuantModel* out) {
  const auto plan = precision_plan(cfg, d, {});
  std::map<std::string, LayerStats> stats;
  for (const auto& kv : plan) stats[kv.first].absmax = 4.0, stats[kv.first].count = 1;
  std::vector<ModelTensor> q;
  QuantSummary sum;
  ASSERT_TRUE(quantize_tensors(f32, plan, stats, CalibMethod::kMinMax, 99.9, 1, &q, &sum).ok());
  std::vector<uint8_t> bytes;
  ASSERT_TRUE(serialize_model(cfg, q, &bytes).ok());
  out->al.storage.assign(bytes.size() + 64, 0);
  out->al.data = out->al.storage.data() + (64 - reinterpret_cast<uintptr_t>(out->al.storage.data()) % 64) % 64;
  std::memcpy(out->al.data, bytes.data(), bytes.size());
  ASSERT_TRUE(parse_model_file(out->al.data, bytes.size(), &out->mf).ok());
}

struct TinyFixture {
  ModelConfig cfg;
  Rig rig;
  std::vector<ModelTensor> f32;
  std::vector<float> frame;
};
void tiny_fixture(TinyFixture* t) {
  ASSERT_TRUE(preset_config("tiny", &t->cfg));
  ASSERT_TRUE(load_rig_file("firmware/rigs/nuscenes6.json", &t->rig).ok());
  for (const NamedTensor& w : make_seeded_weights(t->cfg, 3)) t->f32.push_back(to_model_tensor(w));
  t->frame.resize(static_cast<size_t>(t->cfg.n_cams) * 3 * t->cfg.img_h * t->cfg.img_w);
  ASSERT_TRUE(render_synthetic_frames(t->rig, t->cfg.img_h, t->cfg.img_w, 5, t->frame.data()).ok());
}

TEST(ThreadPool, PooledTokenizerIsBitIdentical) {
  TinyFixture t;
  ASSERT_NO_FATAL_FAILURE(tiny_fixture(&t));
  ThreadPool pool(3);
  for (DType d : {DType::kF32, DType::kI8}) {  // (bf16 shares the task split; qemu runs are slow)
    QuantModel m;
    ASSERT_NO_FATAL_FAILURE(quantized_tiny(t.cfg, t.f32, d, &m));
    const std::vector<float> a = tokens(m.mf, t.rig, t.frame.data(), nullptr),
                             b = tokens(m.mf, t.rig, t.frame.data(), pool.parallel());
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * 4)) << precision_name(d);
  }
}

// Full mode: the decoder blocks (row chunks, one task per head), the view heads (one task
// per camera) and the single-threaded occupancy head give the same bits on 1 and 3 workers.
TEST(ThreadPool, PooledFullModeIsBitIdentical) {
  TinyFixture t;
  ASSERT_NO_FATAL_FAILURE(tiny_fixture(&t));
  ThreadPool pool(3);
  for (DType d : {DType::kF32, DType::kI8}) {
    QuantModel m;
    ASSERT_NO_FATAL_FAILURE(quantized_tiny(t.cfg, t.f32, d, &m));
    const std::vector<float> a = full_outputs(m.mf, t.rig, t.frame.data(), nullptr),
                             b = full_outputs(m.mf, t.rig, t.frame.data(), pool.parallel());
    ASSERT_EQ(a.size(), b.size());
    ASSERT_FALSE(a.empty());
    EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * 4)) << precision_name(d);
  }
}

}  // namespace
}  // namespace dtrt
