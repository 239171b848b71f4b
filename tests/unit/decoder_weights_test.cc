// Malformed decoder weights (runtime/graph/decoder_weights.h): every way a model file's
// decoder and head tensors can be wrong is refused with its own status code and a message
// naming the tensor — by count_decoder_tensors (the all-or-none rule every mode checks at
// init) and by bind_decoder_from_model (what full mode binds). In-memory tiny models with
// one tensor changed.
#include <gtest/gtest.h>

#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "host/host_runtime.h"
#include "host/model_writer.h"
#include "host/seeded_init.h"
#include "runtime/graph/decoder.h"
#include "runtime/graph/decoder_weights.h"
#include "tests/unit/test_rig.h"

namespace dtrt {
namespace {

// The tiny model with `edit` applied to the tensor called `name` (edit returns false to
// drop it).
template <typename Edit>
void tiny_with(const char* name, Edit edit, HostModel* out) {
  ModelConfig cfg;
  ASSERT_TRUE(preset_config("tiny", &cfg));
  std::vector<ModelTensor> ts;
  bool found = false;
  for (const NamedTensor& t : make_seeded_weights(cfg, 3)) {
    ModelTensor m = to_model_tensor(t);
    if (t.name == name) {
      found = true;
      if (!edit(&m)) continue;
    }
    ts.push_back(std::move(m));
  }
  ASSERT_TRUE(found) << name;
  const Status st = model_from_tensors(cfg, ts, out);
  ASSERT_TRUE(st.ok()) << st.message;
}

// An fp32 tensor stored as bf16 (the top half of each float: what dt-quant's bf16 is, up
// to rounding, which does not matter here).
bool to_bf16(ModelTensor* m) {
  std::vector<uint8_t> half(m->data.size() / 2);
  for (size_t i = 0; i < half.size() / 2; ++i) std::memcpy(&half[2 * i], &m->data[4 * i + 2], 2);
  m->data = half;
  m->dtype = DType::kBF16;
  return true;
}

std::string count_message(const HostModel& m, StatusCode* code) {
  uint32_t n = 99;
  const Status st = count_decoder_tensors(m.file, &n);
  *code = st.code;
  EXPECT_EQ(n, 0u) << "no count on an error";
  return st.message;
}

std::string bind_message(const HostModel& m, StatusCode* code) {
  static DecoderWeights w;  // pointers only, but large for the stack of a test
  const Status st = bind_decoder_from_model(m.file, &w);
  *code = st.code;
  return st.message;
}

TEST(DecoderWeights, TheFullModelBindsAndCountsEveryTensor) {
  HostModel m;
  tiny_with("decoder.cls_token", [](ModelTensor*) { return true; }, &m);
  uint32_t n = 0;
  ASSERT_TRUE(count_decoder_tensors(m.file, &n).ok());
  EXPECT_GT(n, 100u);
  StatusCode code;
  EXPECT_EQ(bind_message(m, &code), "");
  EXPECT_EQ(code, StatusCode::kOk);
}

TEST(DecoderWeights, AMissingTensorIsNamed) {
  HostModel m;
  tiny_with("decoder.ray_proj.bias", [](ModelTensor*) { return false; }, &m);
  uint32_t all = 0;
  HostModel full;
  tiny_with("decoder.ray_proj.bias", [](ModelTensor*) { return true; }, &full);
  ASSERT_TRUE(count_decoder_tensors(full.file, &all).ok());
  StatusCode code;
  const std::string counted = count_message(m, &code);
  EXPECT_EQ(code, StatusCode::kMissingTensor);
  EXPECT_EQ(counted, "missing tensor: model file has " + std::to_string(all - 1) + " of the " + std::to_string(all) +
                         " decoder tensors; no tensor 'decoder.ray_proj.bias' (a file holds all or none)");
  EXPECT_EQ(bind_message(m, &code),
            "missing tensor: model file has no tensor 'decoder.ray_proj.bias': full mode needs the decoder and head weights");
  EXPECT_EQ(code, StatusCode::kMissingTensor);
}

TEST(DecoderWeights, AWrongShapeIsNamed) {
  HostModel m;
  tiny_with("heads.occ.cls.bias", [](ModelTensor* t) {
    t->shape = {17};  // 18 classes
    t->data.resize(17 * 4);
    return true;
  }, &m);
  const std::string want = "shape mismatch: decoder tensor 'heads.occ.cls.bias' does not have the shape the config (tiny) needs";
  StatusCode code;
  EXPECT_EQ(count_message(m, &code), want);
  EXPECT_EQ(code, StatusCode::kShapeMismatch);
  EXPECT_EQ(bind_message(m, &code), want);
  EXPECT_EQ(code, StatusCode::kShapeMismatch);
}

// Only Linear and conv weights may be stored in bf16 / int8; a token, embedding or norm
// tensor must be fp32.
TEST(DecoderWeights, AQuantisedNonLinearTensorIsRefused) {
  for (const char* name : {"decoder.cls_token", "decoder.norm.weight", "heads.occ.dw.weight"}) {
    HostModel m;
    tiny_with(name, to_bf16, &m);
    StatusCode code;
    EXPECT_EQ(bind_message(m, &code), std::string("unsupported: decoder tensor '") + name +
                                          "' is BF16; only Linear/conv weights may be quantised");
    EXPECT_EQ(code, StatusCode::kUnsupported);
  }
}

// A quantised Linear weight goes through the stored-precision path; its shape is checked
// there too (same element count, transposed).
TEST(DecoderWeights, AQuantisedLinearOfTheWrongShapeIsRefused) {
  HostModel m;
  tiny_with("decoder.blocks.1.mlp.fc1.weight", [](ModelTensor* t) {
    std::swap(t->shape[0], t->shape[1]);  // [4D, D] -> [D, 4D]
    return to_bf16(t);
  }, &m);
  StatusCode code;
  EXPECT_EQ(bind_message(m, &code),
            "shape mismatch: decoder tensor 'decoder.blocks.1.mlp.fc1.weight' does not have the shape the config (tiny) needs");
  EXPECT_EQ(code, StatusCode::kShapeMismatch);
  // The same tensor in bf16 with its own shape binds.
  HostModel ok;
  tiny_with("decoder.blocks.1.mlp.fc1.weight", to_bf16, &ok);
  EXPECT_EQ(bind_message(ok, &code), "");
}

// Configs bind_decoder_from_model refuses before reading any tensor.
TEST(DecoderWeights, ConfigsWithoutAUsableDecoderAreRefused) {
  ModelFile f;
  ASSERT_TRUE(preset_config("tiny", &f.config));
  f.config.dec_blocks = 0;
  static DecoderWeights w;
  Status st = bind_decoder_from_model(f, &w);
  EXPECT_EQ(st.code, StatusCode::kUnsupported);
  EXPECT_STREQ(st.message, "unsupported: the model config has no decoder (dec_blocks = 0): full mode needs one");
  f.config.dec_blocks = kMaxDecBlocks + 1;
  st = bind_decoder_from_model(f, &w);
  EXPECT_EQ(st.code, StatusCode::kUnsupported);
  EXPECT_STREQ(st.message, "unsupported: dec_blocks 33, this build supports at most 32");
  // Counting cannot walk such a config either; it leaves the error to the binder.
  uint32_t n = 7;
  EXPECT_TRUE(count_decoder_tensors(f, &n).ok());
  EXPECT_EQ(n, 0u);
}

// Decoder::plan and the two inits refuse configs, options and memory they cannot use, each
// with its own message (the Pipeline reaches only some of these: it plans and sizes the
// arenas itself).
std::string plan_message(ModelConfig c, int tile = 64) {
  auto d = std::make_unique<Decoder>();
  DecoderOptions o;
  o.attn_tile = tile;
  return d->plan(c, o).message;
}

TEST(DecoderInit, PlanRefusesDecoderFieldsAndTiles) {
  ModelConfig c;
  ASSERT_TRUE(preset_config("tiny", &c));
  EXPECT_EQ(plan_message(c), "");
  ModelConfig b = c;
  b.dec_blocks = 0;
  EXPECT_EQ(plan_message(b), "unsupported: the model config has no decoder (dec_blocks = 0): full mode needs one");
  b = c;
  b.dec_blocks = kMaxDecBlocks + 1;
  EXPECT_EQ(plan_message(b), "unsupported: dec_blocks 33, this build supports at most 32");
  b = c;
  b.dec_dim = 64;
  EXPECT_EQ(plan_message(b), "unsupported: dec_dim 64 must equal c_tok 128 (the decoder has no input projection)");
  b = c;
  b.dec_heads = 0;
  EXPECT_EQ(plan_message(b), "bad model file: config: dec_dim 128 not divisible by dec_heads 0");
  b.dec_heads = 3;
  EXPECT_EQ(plan_message(b), "bad model file: config: dec_dim 128 not divisible by dec_heads 3");
  EXPECT_EQ(plan_message(c, 0), "invalid argument: attn_tile 0 not in [1, 1024]");
  EXPECT_EQ(plan_message(c, 1025), "invalid argument: attn_tile 1025 not in [1, 1024]");
  b = c;
  b.c_bev = 4;  // the tokenizer fields are validated first
  EXPECT_EQ(plan_message(b), "bad model file: config: c_bev 4 out of range");
}

TEST(DecoderInit, InitRefusesAnUnparsedModelAWrongRigAndShortArenas) {
  HostModel m;
  tiny_with("decoder.cls_token", [](ModelTensor*) { return true; }, &m);
  const Rig rig = nuscenes6();
  const DecoderOptions o;
  auto d = std::make_unique<Decoder>();
  ASSERT_TRUE(d->plan(m.file.config, o).ok());
  const size_t need = d->required_arena_bytes(), planned = d->planned_bytes();
  const size_t persistent = Arena::bytes_needed(0, d->persistent_bytes());
  std::vector<uint8_t> arena(need + 64);
  uint8_t* base = arena.data() + (64 - reinterpret_cast<uintptr_t>(arena.data()) % 64) % 64;  // 64-byte aligned

  EXPECT_STREQ(d->run().message, "invalid argument: decoder run() before a successful init()");
  EXPECT_STREQ(d->init(ModelFile(), rig, base, need, o).message, "invalid argument: model file not parsed");
  EXPECT_STREQ(d->init_shared(ModelFile(), rig, base, planned, base, need, o).message,
               "invalid argument: model file not parsed");
  Rig five = rig;
  five.n_cams = 5;
  EXPECT_STREQ(d->init(m.file, five, base, need, o).message,
               (std::string("bad rig: rig '") + rig.name + "' has 5 cameras, the model expects 6").c_str());
  const std::string short_arena = "arena too small: arena is " + std::to_string(need - 1) + " bytes, the decoder needs " +
                                  std::to_string(need);
  EXPECT_EQ(std::string(d->init(m.file, rig, base, need - 1, o).message), short_arena);
  EXPECT_EQ(std::string(d->init(m.file, rig, nullptr, need, o).message),
            "arena too small: arena is " + std::to_string(need) + " bytes, the decoder needs " + std::to_string(need));
  EXPECT_FALSE(d->run().ok()) << "a failed init leaves the decoder unusable";

  // Shared: the planned region (null, short, misaligned), then the persistent arena.
  const std::string region = "arena too small: shared planned region is ";
  const std::string wants = " bytes (64-byte aligned), the decoder needs " + std::to_string(planned);
  EXPECT_EQ(std::string(d->init_shared(m.file, rig, nullptr, planned, base, persistent, o).message), region + "0" + wants);
  EXPECT_EQ(std::string(d->init_shared(m.file, rig, base, planned - 1, base, persistent, o).message),
            region + std::to_string(planned - 1) + wants);
  EXPECT_EQ(std::string(d->init_shared(m.file, rig, base + 8, planned, base, persistent, o).message),
            region + std::to_string(planned) + wants);
  std::vector<uint8_t> shared(planned + 64);
  uint8_t* sbase = shared.data() + (64 - reinterpret_cast<uintptr_t>(shared.data()) % 64) % 64;
  EXPECT_EQ(std::string(d->init_shared(m.file, rig, sbase, planned, base, persistent - 1, o).message),
            "arena too small: decoder persistent arena is " + std::to_string(persistent - 1) + " bytes, it needs " +
                std::to_string(persistent));
  EXPECT_EQ(std::string(d->init_shared(m.file, rig, sbase, planned, base, persistent, o).message), "");

  // A kernel set this build or CPU does not run.
  DecoderOptions bad = o;
  bad.kernels = "no-such-set";
  EXPECT_STREQ(d->init(m.file, rig, base, need, bad).message,
               "unsupported: kernel set 'no-such-set' is not available on this build and CPU");
  EXPECT_STREQ(d->init(m.file, rig, base, need, o).message, "");
}

}  // namespace
}  // namespace dtrt
