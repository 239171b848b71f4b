// dt-synth: writes synthetic-world samples with exact ground truth (host/synthetic_truth.h),
// one safetensors file per (drive, frame), into DIR/train/ or DIR/heldout/ by the fixed
// split (seed % 10 == 9 is held out). docs/training.md describes the files.
//   dt-synth [--rig R] [--seed S] [--frames N] -o DIR [--scenes M] [--frame-step K]
//            [--preset tiny|ecu|paper | --size WxH] [--extent x0,y0,z0,x1,y1,z1]
//            [--grid NX,NY,NZ] [--vis-scale V] [--split train|heldout|all] [--threads T]
// Drives S … S+M−1, frames 0, K, 2K, … (N of them) of each.
#include <sys/stat.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "host/cli.h"
#include "host/parse_number.h"
#include "host/regular_file.h"
#include "host/rig_file.h"
#include "host/synthetic_truth.h"
#include "runtime/core/config.h"

using namespace dtrt;

namespace {

bool make_dir(const std::string& p) { return ::mkdir(p.c_str(), 0755) == 0 || errno == EEXIST; }

// "a,b,c": exactly n numbers, each read whole by host/parse_number.h (in [lo, hi]).
template <class T>
bool parse_list(const std::string& s, size_t n, T lo, T hi, T* out) {
  std::stringstream ss(s);
  std::string item;
  size_t i = 0;
  char why[96];
  while (std::getline(ss, item, ',')) {
    if (i >= n || !parse_number(item.c_str(), lo, hi, &out[i], why, sizeof why)) return false;
    ++i;
  }
  return i == n && (s.empty() || s.back() != ',');
}

struct Job {
  uint64_t seed;
  uint32_t frame;
  std::string path;
};

}  // namespace

int main(int argc, char** argv) {
  Cli cli("dt-synth", "Synthetic-world samples with exact ground truth, one safetensors file per (drive, frame), "
                      "split into train/ and heldout/ (docs/training.md).");
  std::string rig_path = default_rig_path(), out_dir, preset = "tiny", extent, grid, split = "all";
  uint64_t seed = 1;
  uint32_t frames = 1, scenes = 1, step = 1, vis_scale = 2, size_w = 0, size_h = 0;
  int threads = 2;
  cli.rig(&rig_path);
  cli.number("--seed", &seed, uint64_t{0}, UINT64_MAX - 1000000, "first drive seed");
  cli.number("--frames", &frames, 1u, 100000u, "frames per drive");
  cli.number("--scenes", &scenes, 1u, 1000000u, "drives: seeds S ... S+M-1");
  cli.number("--frame-step", &step, 1u, 1000u, "frames 0, K, 2K, ...");
  cli.out(&out_dir, "DIR", "output directory (DIR/train/, DIR/heldout/)").required();
  cli.choice("--preset", &preset, {"tiny", "ecu", "paper"}, "image size of this preset's model input");
  cli.size("--size", &size_w, &size_h, 1, 1, 8192, "image size WxH instead of the preset's");
  cli.text("--extent", &extent, "X0,Y0,Z0,X1,Y1,Z1", "occupancy extent in metres (default: the preset's occupancy head, occ_range)");
  cli.text("--grid", &grid, "NX,NY,NZ", "occupancy voxels (default: the preset's occupancy head, occ_grid)");
  cli.number("--vis-scale", &vis_scale, 1u, 8u, "visibility rays per pixel along each axis");
  cli.choice("--split", &split, {"train", "heldout", "all"}, "which split to write");
  cli.threads(&threads, 1, "samples written at the same time");
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;

  ModelConfig cfg;
  preset_config(preset.c_str(), &cfg);
  SampleSpec base;
  base.img_h = cfg.img_h, base.img_w = cfg.img_w, base.vis_scale = vis_scale;
  // The ground truth lines up voxel for voxel with the preset's occupancy head by default.
  for (int i = 0; i < 6; ++i) base.occ.extent[i] = cfg.occ_range[i];
  if (size_w) base.img_w = size_w, base.img_h = size_h;
  if (!extent.empty() && !parse_list(extent, 6, -1e6, 1e6, base.occ.extent)) {
    std::fprintf(stderr, "dt-synth: --extent '%s': want six numbers x0,y0,z0,x1,y1,z1\n", extent.c_str());
    return kExitUsage;
  }
  uint32_t g[3] = {cfg.occ_grid[0], cfg.occ_grid[1], cfg.occ_grid[2]};
  if (!grid.empty() && !parse_list(grid, 3, 1u, 100000u, g)) {
    std::fprintf(stderr, "dt-synth: --grid '%s': want three positive integers NX,NY,NZ\n", grid.c_str());
    return kExitUsage;
  }
  base.occ.nx = g[0], base.occ.ny = g[1], base.occ.nz = g[2];
  Status st = validate_occupancy_spec(base.occ);
  if (!st.ok()) {
    std::fprintf(stderr, "dt-synth: %s\n", st.message);
    return kExitUsage;
  }
  Rig rig;
  if (!(st = load_rig_file(rig_path, &rig)).ok()) {
    std::fprintf(stderr, "dt-synth: %s\n", st.message);
    return kExitError;
  }
  std::string rig_text;  // copied into every sample's metadata
  if (!(st = read_regular_file(rig_path, &rig_text, UINT64_MAX, "rig file")).ok()) {
    std::fprintf(stderr, "dt-synth: %s\n", st.message);
    return kExitError;
  }

  std::vector<Job> jobs;
  for (const char* sp : {"train", "heldout"}) {
    if (split != "all" && split != sp) continue;
    if (!make_dir(out_dir) || !make_dir(out_dir + "/" + sp)) {
      std::fprintf(stderr, "dt-synth: cannot create %s/%s: %s\n", out_dir.c_str(), sp, std::strerror(errno));
      return kExitError;
    }
  }
  for (uint64_t s = seed; s < seed + scenes; ++s) {
    const char* sp = synthetic_split_name(s);
    if (split != "all" && split != sp) continue;
    for (uint32_t f = 0; f < frames; ++f) {
      char name[64];
      std::snprintf(name, sizeof name, "/s%06llu_f%04u.safetensors", static_cast<unsigned long long>(s), f * step);
      jobs.push_back({s, f * step, out_dir + "/" + sp + name});
    }
  }
  std::atomic<size_t> next{0};
  std::atomic<bool> failed{false};
  std::string first_error;
  std::mutex mu;
  auto worker = [&]() {
    for (size_t i = next++; i < jobs.size() && !failed; i = next++) {
      SampleSpec spec = base;
      spec.seed = jobs[i].seed, spec.frame = jobs[i].frame;
      const Status s = write_synthetic_sample(rig, rig_text, spec, jobs[i].path);
      if (!s.ok()) {
        std::lock_guard<std::mutex> lock(mu);
        if (!failed.exchange(true)) first_error = jobs[i].path + ": " + s.message;
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (std::thread& t : pool) t.join();
  if (failed) {
    std::fprintf(stderr, "dt-synth: %s\n", first_error.c_str());
    return kExitError;
  }
  size_t held = 0;
  for (const Job& j : jobs) held += synthetic_is_heldout(j.seed);
  std::printf("dt-synth: wrote %zu samples (%zu train, %zu held-out) of %ux%u images, %ux%ux%u voxels to %s\n",
              jobs.size(), jobs.size() - held, held, base.img_w, base.img_h, base.occ.nx, base.occ.ny, base.occ.nz,
              out_dir.c_str());
  return kExitOk;
}
