// dt-init: seeded weights for a preset (safetensors, with the config in __metadata__)
// and, optionally, a seeded synthetic input frame set (`images` [n_cams, 3, H, W], the
// scene of host/synthetic_scene.h rendered for the rig).
//   dt-init [--preset tiny|ecu|paper] [--seed S] -o W.safetensors
//           [--inputs-out IN.safetensors [--rig RIG.json] [--frame-seed S]]
//           [--set NAME=VALUE ...]   (config fields over the preset, e.g. --set occ_refine=1)
#include <cstdio>
#include <string>
#include <vector>

#include "host/cli.h"
#include "host/config_json.h"
#include "host/rig_file.h"
#include "host/safetensors.h"
#include "host/seeded_init.h"
#include "host/synthetic_scene.h"

using namespace dtrt;

namespace {

int fail(const Status& s) {
  std::fprintf(stderr, "dt-init: %s\n", s.message);
  return kExitError;
}

Status write_weights(const ModelConfig& cfg, uint64_t seed, const std::string& path) {
  SafetensorsWriter w;
  for (const NamedTensor& t : make_seeded_weights(cfg, seed))
    w.add(t.name, DType::kF32, t.shape, t.data.data(), t.data.size() * sizeof(float));
  w.set_metadata("config", config_to_json(cfg));
  w.set_metadata("seed", std::to_string(seed));
  return w.write(path);
}

Status write_inputs(const ModelConfig& cfg, const std::string& rig_path, uint64_t frame_seed, const std::string& path) {
  Rig rig;
  DTRT_RETURN_IF_ERROR(load_rig_file(rig_path, &rig));
  DTRT_RETURN_IF_ERROR(check_rig_for_model(rig, cfg));
  std::vector<float> img(static_cast<size_t>(rig.n_cams) * 3 * cfg.img_h * cfg.img_w);
  DTRT_RETURN_IF_ERROR(render_synthetic_frames(rig, cfg.img_h, cfg.img_w, frame_seed, img.data()));
  SafetensorsWriter w;
  w.add("images", DType::kF32, {rig.n_cams, 3, cfg.img_h, cfg.img_w}, img.data(), img.size() * sizeof(float));
  w.set_metadata("frame_seed", std::to_string(frame_seed));
  return w.write(path);
}

}  // namespace

int main(int argc, char** argv) {
  Cli cli("dt-init", "Seeded weights for a preset and, optionally, a seeded synthetic input frame set.");
  std::string preset = "tiny", weights, inputs, rig_path = default_rig_path();
  uint64_t seed = 1, frame_seed = 1;
  cli.choice("--preset", &preset, {"tiny", "ecu", "paper"}, "model preset");
  cli.number("--seed", &seed, uint64_t{0}, UINT64_MAX, "seed of the weights");
  const CliOpt out = cli.out(&weights, "W.safetensors", "write the seeded weights (safetensors, config in the metadata)");
  const CliOpt in = cli.output_file("--inputs-out", &inputs, "IN.safetensors", "write a synthetic input frame set ('images')");
  cli.rig(&rig_path, false, "rig the input frames are rendered for");
  cli.number("--frame-seed", &frame_seed, uint64_t{0}, UINT64_MAX, "seed of the synthetic scene");
  std::vector<std::string> sets;
  cli.texts("--set", &sets, "NAME=VALUE", "a config field over the preset, e.g. occ_refine=1 (repeatable)");
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  if (in.given() && rig_path.empty()) return cli.no_rig();
  if (!out.given() && !in.given()) {
    std::fprintf(stderr, "dt-init: give -o W.safetensors and/or --inputs-out IN.safetensors\n");
    return kExitUsage;
  }
  ModelConfig cfg;
  preset_config(preset.c_str(), &cfg);
  Status s;
  for (const std::string& kv : sets)
    if (!(s = config_set(kv, &cfg)).ok()) {
      std::fprintf(stderr, "dt-init: --set: %s\n", s.message);
      return kExitUsage;
    }
  if (out.given() && !(s = write_weights(cfg, seed, weights)).ok()) return fail(s);
  if (in.given() && !(s = write_inputs(cfg, rig_path, frame_seed, inputs)).ok()) return fail(s);
  return kExitOk;
}
