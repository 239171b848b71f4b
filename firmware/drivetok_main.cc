// drivetok: the frame loop. Six camera frames in, one scene-token file out per frame set.
//   drivetok --model M.dtm --rig firmware/rigs/nuscenes6.json [--frames N] [--seed S]
//            [--out tokens.dtt | --out-dir DIR] [--arena-bytes N]
// The frames come from the synthetic source (a procedural scene rendered for the rig);
// the V4L2 / libcamera / replay sources join in firmware/ with the camera issue.
// Everything is allocated at start-up: the arena (sized by the runtime), the model bytes.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "firmware/rig_file.h"
#include "firmware/synthetic_scene.h"
#include "firmware/token_file.h"
#include "tools/common/host_runtime.h"

using namespace dtrt;

namespace {
int fail(const Status& s) {
  std::fprintf(stderr, "drivetok: %s\n", s.message);
  return 1;
}
int usage() {
  std::fprintf(stderr,
               "usage: drivetok --model M.dtm --rig RIG.json [--frames N] [--seed S] [--out FILE.dtt | --out-dir DIR]\n"
               "                [--arena-bytes N]\n");
  return 2;
}
}  // namespace

int main(int argc, char** argv) {
  std::string model_path, rig_path, out_file, out_dir;
  long frames = 1;
  size_t arena_bytes = 0;  // 0: exactly what the runtime asks for
  uint64_t seed = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) return usage();
    const std::string v = argv[++i];
    if (a == "--model") model_path = v;
    else if (a == "--rig") rig_path = v;
    else if (a == "--frames") frames = std::strtol(v.c_str(), nullptr, 10);
    else if (a == "--seed") seed = std::strtoull(v.c_str(), nullptr, 10);
    else if (a == "--out") out_file = v;
    else if (a == "--out-dir") out_dir = v;
    else if (a == "--arena-bytes") arena_bytes = std::strtoull(v.c_str(), nullptr, 10);
    else return usage();
  }
  if (model_path.empty() || rig_path.empty() || frames < 1) return usage();
  if (out_file.empty() && out_dir.empty()) out_file = "tokens.dtt";

  HostModel model;
  Status s = load_model(model_path, &model);
  if (!s.ok()) return fail(s);
  Rig rig;
  if (!(s = load_rig_file(rig_path, &rig)).ok()) return fail(s);
  HostTokenizer ht;
  const double t_init = now_seconds();
  if (arena_bytes == 0) {
    if (!(s = make_tokenizer(model.file, rig, TokenizerOptions(), &ht)).ok()) return fail(s);
  } else {  // a fixed arena, as on an ECU: too small must be a clear init error
    ht.arena.assign(arena_bytes, 0);
    if (!(s = ht.tok->init(model.file, rig, ht.arena.data(), arena_bytes, TokenizerOptions())).ok()) return fail(s);
  }
  const double init_s = now_seconds() - t_init;
  const ModelConfig& cfg = model.file.config;
  const TensorView input = ht.tok->input();
  const TensorView tokens = ht.tok->scene_tokens();

  std::vector<double> times;
  std::string last_path;
  for (long f = 0; f < frames; ++f) {
    const uint64_t capture_ns = static_cast<uint64_t>(now_seconds() * 1e9);
    if (!(s = render_synthetic_frames(rig, cfg.img_h, cfg.img_w, seed + static_cast<uint64_t>(f), input.f32())).ok())
      return fail(s);
    const double t0 = now_seconds();
    if (!(s = ht.tok->run()).ok()) return fail(s);
    times.push_back(now_seconds() - t0);
    TokenFileHeader h;
    h.frame_id = static_cast<uint64_t>(f);
    h.capture_timestamp_ns = capture_ns;
    h.camera_valid = (1u << rig.n_cams) - 1;  // the synthetic source always delivers
    h.channels = cfg.c_tok;
    if (!out_dir.empty()) {
      char name[64];
      std::snprintf(name, sizeof name, "/tokens_%06ld.dtt", f);
      last_path = out_dir + name;
    } else {
      last_path = out_file;
    }
    if (!(s = write_token_file(last_path, h, tokens.data)).ok()) return fail(s);
  }
  std::vector<double> sorted = times;
  std::sort(sorted.begin(), sorted.end());
  const double median = sorted[sorted.size() / 2];
  double sum = 0, sq = 0;
  const float* t = tokens.f32();
  for (int64_t i = 0; i < tokens.numel(); ++i) sum += static_cast<double>(t[i]), sq += static_cast<double>(t[i]) * t[i];
  const double mean = sum / static_cast<double>(tokens.numel());
  std::printf("drivetok: preset %s, rig %s (%u cameras), %ld frame(s)\n", cfg.preset, rig.name, rig.n_cams, frames);
  std::printf("drivetok: tokens      %s  [32 x 32 x %u] f32, mean %.4f std %.4f\n", last_path.c_str(), cfg.c_tok, mean,
              std::sqrt(sq / static_cast<double>(tokens.numel()) - mean * mean));
  std::printf("drivetok: arena       %zu bytes (%.1f MiB; planned %zu, lower bound %zu, ratio %.3f)\n",
              ht.arena.size(), static_cast<double>(ht.arena.size()) / 1048576.0, ht.tok->summary().planned_bytes,
              ht.tok->summary().lower_bound,
              static_cast<double>(ht.tok->summary().planned_bytes) / static_cast<double>(ht.tok->summary().lower_bound));
  std::printf("drivetok: weights     %zu bytes (model file)\n", model.file.size);
  std::printf("drivetok: init        %.3f s\n", init_s);
  std::printf("drivetok: per frame   %.3f s median over %zu frame(s) (fp32 scalar reference kernels, 1 thread)\n",
              median, times.size());
  return 0;
}
