// Writes the seed corpora of the fuzz targets from valid files: a micro model file (a
// custom config small enough that the fuzzer runs fast), the tiny-preset safetensors
// header, the nuscenes6 rig, a scene-token file; a two-frame NV12 recording, a shm ring
// segment holding two frame sets, camera specs of every kind; one small valid input per
// dt-op OP (the OP's index byte, then its safetensors file).
//   dt-fuzz-seeds OUT_DIR
#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "firmware/dtraw.h"
#include "firmware/token_sink.h"
#include "host/token_file.h"
#include "host/model_writer.h"
#include "host/safetensors.h"
#include "host/seeded_init.h"

using namespace dtrt;

static void save(const std::string& path, const std::vector<uint8_t>& b) {
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

// A 16x8 NV12 recording of two frames (record headers, then bytes counting up).
static std::vector<uint8_t> dtraw_seed() {
  ImageLayout l;
  l.format = PixelFormat::kNV12;
  l.width = 16, l.height = 8, l.stride[0] = l.stride[1] = 16;
  DtrawHeader h;
  if (!make_dtraw_header(l, &h).ok()) return {};
  std::vector<uint8_t> b(64 + 2 * static_cast<size_t>(h.record_bytes));
  std::memcpy(b.data(), &h, 64);
  for (size_t i = 64; i < b.size(); ++i) b[i] = static_cast<uint8_t>(i);
  return b;
}

// The bytes of a real ring segment of two slots, one channel, after two frame sets.
static std::vector<uint8_t> ring_seed() {
  const std::string name = "/dt-fuzz-seed-" + std::to_string(getpid());
  ShmRingSink sink;
  TokenFileHeader h;
  h.channels = 1;
  std::vector<float> tokens(32 * 32, 0.25f);
  if (!sink.open(name.c_str(), 2, tokens.size() * 4).ok()) return {};
  for (uint64_t k = 0; k < 2; ++k) {
    h.frame_id = k;
    (void)sink.publish(h, tokens.data());
  }
  std::vector<uint8_t> bytes;
  const int fd = shm_open(name.c_str(), O_RDONLY, 0);
  if (fd >= 0) {
    const off_t n = lseek(fd, 0, SEEK_END);
    bytes.resize(static_cast<size_t>(n));
    if (pread(fd, bytes.data(), bytes.size(), 0) != n) bytes.clear();
    close(fd);
  }
  return bytes;
}

static void save_specs(const std::string& dir) {
  const char* specs[] = {"v4l2:/dev/video2,fmt=NV12,size=1600x900,fps=30,buffers=6", "synthetic,stall_after=3,seed=9",
                         "replay:/data/run1/CAM_FRONT.dtraw,loop=1,fps=12", "libcamera:0,fmt=YUYV,size=640x360"};
  for (size_t i = 0; i < sizeof specs / sizeof *specs; ++i)
    save(dir + "/spec" + std::to_string(i), std::vector<uint8_t>(specs[i], specs[i] + std::strlen(specs[i])));
}

// One f32 tensor of `shape` filled with small varied values.
static void add_f32(SafetensorsWriter* w, const char* name, const std::vector<int64_t>& shape) {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  std::vector<float> v(static_cast<size_t>(n));
  for (size_t i = 0; i < v.size(); ++i) v[i] = 0.25f * static_cast<float>(i % 7) - 0.5f;
  w->add(name, DType::kF32, shape, v.data(), v.size() * sizeof(float));
}

static bool save_op_seed(const std::string& path, uint8_t op, const SafetensorsWriter& w) {
  std::vector<uint8_t> bytes;
  if (!w.serialize(&bytes).ok()) return false;
  bytes.insert(bytes.begin(), op);
  save(path, bytes);
  return true;
}

// The OP order of tests/fuzz/kernel_op_fuzz.cc: msda, layernorm, gemm, masked_attention.
static bool save_kernel_op_seeds(const std::string& dir) {
  SafetensorsWriter msda, ln, gemm, att;
  add_f32(&msda, "value", {1, 20, 2, 4});
  const int64_t shapes[4] = {4, 4, 2, 2};
  msda.add("spatial_shapes", DType::kI64, {2, 2}, shapes, sizeof shapes);
  add_f32(&msda, "sampling_locations", {1, 3, 2, 2, 2, 2});
  add_f32(&msda, "attention_weights", {1, 3, 2, 2, 2});
  add_f32(&ln, "x", {3, 8});
  add_f32(&ln, "weight", {8});
  add_f32(&ln, "bias", {8});
  const float eps = 1e-5f;
  ln.add("eps", DType::kF32, {1}, &eps, sizeof eps);
  add_f32(&gemm, "a", {3, 5});
  add_f32(&gemm, "b", {5, 4});
  add_f32(&gemm, "bias", {4});
  add_f32(&att, "q", {2, 5, 4});
  add_f32(&att, "k", {2, 6, 4});
  add_f32(&att, "v", {2, 6, 4});
  std::vector<uint8_t> mask(30);
  for (size_t i = 0; i < mask.size(); ++i) mask[i] = i % 3 != 0;
  att.add("mask", DType::kU8, {5, 6}, mask.data(), mask.size());
  const int64_t tile[2] = {2, 4};
  att.add("tile", DType::kI64, {2}, tile, sizeof tile);
  return save_op_seed(dir + "/msda.bin", 0, msda) && save_op_seed(dir + "/layernorm.bin", 1, ln) &&
         save_op_seed(dir + "/gemm.bin", 2, gemm) && save_op_seed(dir + "/masked_attention.bin", 3, att);
}

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  const std::string out = argv[1];
  ModelConfig c;
  preset_config("tiny", &c);
  std::strcpy(c.preset, "micro");
  c.n_cams = 1, c.img_h = 32, c.img_w = 32, c.vit_dim = 8, c.vit_depth = 3, c.vit_heads = 2, c.vit_mlp = 16;
  c.vit_out_idx[0] = 0, c.vit_out_idx[1] = 1, c.vit_out_idx[2] = 2;
  c.c_bev = 8, c.bev_h = c.bev_w = 32, c.tok_patch = 1, c.c_tok = 8, c.ffn_dim = 16;
  c.dec_blocks = c.dec_dim = c.dec_heads = 0;  // tokenizer only: keeps the seed small
  std::vector<ModelTensor> ts;
  for (const NamedTensor& t : make_seeded_weights(c, 1)) ts.push_back(to_model_tensor(t));
  std::vector<uint8_t> bytes;
  Status s = serialize_model(c, ts, &bytes);
  if (!s.ok()) { std::fprintf(stderr, "%s\n", s.message); return 1; }
  save(out + "/model_file/micro.dtm", bytes);

  SafetensorsWriter w;
  for (size_t i = 0; i < 6 && i < ts.size(); ++i) {
    std::vector<int64_t> shape(ts[i].shape.begin(), ts[i].shape.end());
    w.add(ts[i].name, DType::kF32, shape, ts[i].data.data(), ts[i].data.size());
  }
  w.set_metadata("config", "{}");
  if (!(s = w.serialize(&bytes)).ok()) return 1;
  save(out + "/safetensors/small.safetensors", bytes);

  if (!save_kernel_op_seeds(out + "/kernel_op")) return 1;

  std::vector<float> tokens(32 * 32 * 4, 0.5f);
  TokenFileHeader h;
  h.channels = 4;
  h.camera_valid = 0x3f;
  std::vector<uint8_t> tok(64 + tokens.size() * 4);
  encode_token_header(h, tok.data());
  std::memcpy(tok.data() + 64, tokens.data(), tokens.size() * 4);
  save(out + "/token_file/small.dtt", tok);
  save(out + "/dtraw/nv12.dtraw", dtraw_seed());
  save(out + "/shm_ring/ring.bin", ring_seed());
  save_specs(out + "/camera_spec");
  return 0;
}
