// dt-vis: pictures and outputs of the decoder ("full" mode).
//
//   dt-vis --rig RIG.json (--preset P | --model M.dtm) --mask MASK.png [--cells] [--scale S]
//       The BEV visibility mask of docs/model.md §6 as a PNG: one colour per camera, the mean
//       colour where cameras overlap, black where no camera sees. Up is +x (forward), left
//       is +y (left), the ego vehicle (a white square) in the middle. Default: the decoder's
//       token mask M (32×32 scene tokens); --cells: the same test per BEV cell, the finer
//       wedges. Needs only the config (a preset or a model file) and the rig.
//
//   dt-vis --model M.dtm --rig RIG.json --inputs IN.safetensors [-o OUT.safetensors]
//          [--views PREFIX] [--keep-stages] [--tile N] [--frames N] [--threads N] [--kernels K]
//          [--camera-valid MASK]
//       Runs the model in full mode on IN's `images` [n_cams, 3, H, W]. --out writes the
//       decoder's outputs (docs/model.md "Stage outputs", full mode), scene_tokens and
//       decoder.token_vis, and with --keep-stages the tokenizer's stages too (the golden
//       test). --views writes PREFIX_{input,rgb,depth,semantics,occupancy}.png: the six
//       views in a grid (per-picture min-max scaling; semantics and occupancy as class
//       colours, occupancy seen from above: the class of the highest non-empty voxel).
//       --frames N runs N frames and prints the median time of one. --camera-valid runs them
//       as if only the cameras of MASK had delivered (Pipeline::run(camera_valid), as dt-run).
#include <algorithm>
#include <map>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "host/cli.h"
#include "host/rig_file.h"
#include "host/safetensors.h"
#include "runtime/geometry/view_geometry.h"
#include "runtime/graph/pipeline.h"
#include "host/host_runtime.h"
#include "host/png.h"
#include "host/thread_pool.h"

using namespace dtrt;

namespace {

int fail(const Status& s) {
  std::fprintf(stderr, "dt-vis: %s\n", s.message);
  return 1;
}

const uint8_t kCamColours[kMaxCams][3] = {{230, 25, 75},  {60, 180, 75},  {0, 130, 200},  {255, 225, 25},
                                          {145, 30, 180}, {70, 240, 240}, {245, 130, 48}, {240, 50, 230}};
// 18 class colours (17 semantic classes + empty, nuScenes-lidarseg order is not implied).
const uint8_t kClassColours[18][3] = {
    {0, 0, 0},       {112, 128, 144}, {220, 20, 60},  {255, 127, 80},  {255, 158, 0}, {233, 150, 70},
    {255, 61, 99},   {0, 0, 230},     {47, 79, 79},   {255, 140, 0},   {255, 99, 71}, {0, 207, 191},
    {175, 0, 75},    {75, 0, 75},     {112, 180, 60}, {222, 184, 135}, {0, 175, 0},   {40, 40, 40}};

// BEV picture of a [n_cams][gh][gw] visibility grid (row h ↔ y, column w ↔ x).
std::vector<uint8_t> bev_picture(const uint8_t* vis, uint32_t cams, uint32_t gh, uint32_t gw, int s, int* W, int* H) {
  *W = static_cast<int>(gh) * s, *H = static_cast<int>(gw) * s;  // columns run along y, rows along x
  std::vector<uint8_t> px(static_cast<size_t>(*W) * static_cast<size_t>(*H) * 3, 0);
  for (int r = 0; r < *H; ++r)
    for (int q = 0; q < *W; ++q) {
      const uint32_t w = gw - 1 - static_cast<uint32_t>(r / s);  // up = +x
      const uint32_t h = gh - 1 - static_cast<uint32_t>(q / s);  // left = +y
      int n = 0, acc[3] = {0, 0, 0};
      for (uint32_t c = 0; c < cams; ++c)
        if (vis[(static_cast<size_t>(c) * gh + h) * gw + w]) {
          ++n;
          for (int k = 0; k < 3; ++k) acc[k] += kCamColours[c][k];
        }
      uint8_t* p = &px[(static_cast<size_t>(r) * static_cast<size_t>(*W) + static_cast<size_t>(q)) * 3];
      for (int k = 0; k < 3 && n > 0; ++k) p[k] = static_cast<uint8_t>(acc[k] / n);
      // A faint grid between scene tokens; the ego square in the middle (±2 m).
      const bool edge = s >= 8 && (r % s == 0 || q % s == 0);
      if (edge)
        for (int k = 0; k < 3; ++k) p[k] = static_cast<uint8_t>(p[k] * 3 / 4);
      if (std::abs(r - *H / 2) < *H / 50 + 1 && std::abs(q - *W / 2) < *W / 100 + 1) p[0] = p[1] = p[2] = 255;
    }
  return px;
}

int write_mask(const ModelConfig& cfg, const Rig& rig, const std::string& path, bool cells, int scale) {
  std::vector<uint8_t> vis;
  uint32_t gh = kTokGrid, gw = kTokGrid;
  if (cells) {
    gh = cfg.bev_h, gw = cfg.bev_w;
    vis.resize(static_cast<size_t>(cfg.n_cams) * gh * gw);
    compute_cell_visibility(cfg, rig, vis.data());
  } else {
    vis.resize(static_cast<size_t>(cfg.n_cams) * kTokGrid * kTokGrid);
    compute_token_visibility(cfg, rig, vis.data());
  }
  if (scale <= 0) scale = static_cast<int>(std::max(1u, 512 / gw));
  int W, H;
  const std::vector<uint8_t> px = bev_picture(vis.data(), cfg.n_cams, gh, gw, scale, &W, &H);
  Status s = write_png(path, W, H, 3, px.data());
  if (!s.ok()) return fail(s);
  int seen_by[kMaxCams + 1] = {0};
  for (uint32_t i = 0; i < gh * gw; ++i) {
    int n = 0;
    for (uint32_t c = 0; c < cfg.n_cams; ++c) n += vis[c * gh * gw + i];
    ++seen_by[n];
  }
  std::printf("dt-vis: %s mask (%u x %u %s, %s rig, 8 height slices) -> %s (%dx%d)\n", cells ? "cell" : "token", gh, gw,
              cells ? "BEV cells" : "scene tokens", rig.name, path.c_str(), W, H);
  for (uint32_t c = 0; c < cfg.n_cams; ++c) {
    int n = 0;
    for (uint32_t i = 0; i < gh * gw; ++i) n += vis[c * gh * gw + i];
    std::printf("  camera %u %-16s colour (%3u,%3u,%3u): sees %5d of %u\n", c, rig.cams[c].name, kCamColours[c][0],
                kCamColours[c][1], kCamColours[c][2], n, gh * gw);
  }
  std::printf("  seen by 0 cameras (black): %d, by 1: %d, by 2: %d, by 3+: %d\n", seen_by[0], seen_by[1], seen_by[2],
              static_cast<int>(gh * gw) - seen_by[0] - seen_by[1] - seen_by[2]);
  return 0;
}

// Lays the n_cams images [cam][H][W][ch] out 2 rows × ceil(n/2) columns, 4 px apart.
struct Grid {
  int cols, rows, W, H, img_w, img_h;
  std::vector<uint8_t> px;
  Grid(int n, int w, int h) : cols((n + 1) / 2), rows(n > 1 ? 2 : 1), img_w(w), img_h(h) {
    W = cols * w + (cols - 1) * 4, H = rows * h + (rows - 1) * 4;
    px.assign(static_cast<size_t>(W) * static_cast<size_t>(H) * 3, 32);
  }
  uint8_t* at(int cam, int y, int x) {
    const int gx = (cam % cols) * (img_w + 4) + x, gy = (cam / cols) * (img_h + 4) + y;
    return &px[(static_cast<size_t>(gy) * static_cast<size_t>(W) + static_cast<size_t>(gx)) * 3];
  }
};

uint8_t scaled(float v, float lo, float hi) {
  const float t = hi > lo ? (v - lo) / (hi - lo) : 0.5f;
  return static_cast<uint8_t>(std::lround(255.0f * std::min(1.0f, std::max(0.0f, t))));
}

// value(cam, y, x, k) for k < 3 (gray: k = 0 only).
template <typename F>
Status write_views(const std::string& path, int cams, int w, int h, bool gray, F value) {
  float lo = INFINITY, hi = -INFINITY;
  for (int c = 0; c < cams; ++c)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        for (int k = 0; k < (gray ? 1 : 3); ++k) {
          const float v = value(c, y, x, k);
          lo = std::min(lo, v), hi = std::max(hi, v);
        }
  Grid g(cams, w, h);
  for (int c = 0; c < cams; ++c)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        for (int k = 0; k < 3; ++k) g.at(c, y, x)[k] = scaled(value(c, y, x, gray ? 0 : k), lo, hi);
  return write_png(path, g.W, g.H, 3, g.px.data());
}

Status write_all_views(const Pipeline& pipe, const ModelConfig& c, const std::vector<float>& images,
                       const std::string& prefix) {
  const int cams = static_cast<int>(c.n_cams), W = static_cast<int>(c.img_w), H = static_cast<int>(c.img_h);
  const Decoder& d = pipe.decoder();
  const float* rgb = d.output(Decoder::kOutRgb).f32();
  const float* depth = d.output(Decoder::kOutDepth).f32();
  const float* sem = d.output(Decoder::kOutSemantics).f32();
  const size_t HW = static_cast<size_t>(H) * static_cast<size_t>(W);
  Status s = write_views(prefix + "_input.png", cams, W, H, false, [&](int cam, int y, int x, int k) {
    return images[(static_cast<size_t>(cam) * 3 + static_cast<size_t>(k)) * HW + static_cast<size_t>(y) * W + x];
  });
  if (s.ok())
    s = write_views(prefix + "_rgb.png", cams, W, H, false, [&](int cam, int y, int x, int k) {
      return rgb[((static_cast<size_t>(cam) * HW + static_cast<size_t>(y) * W + x) * 3) + static_cast<size_t>(k)];
    });
  if (s.ok())
    s = write_views(prefix + "_depth.png", cams, W, H, true, [&](int cam, int y, int x, int) {
      return -depth[static_cast<size_t>(cam) * HW + static_cast<size_t>(y) * W + x];  // near = bright
    });
  if (!s.ok()) return s;
  Grid g(cams, W, H);
  for (int cam = 0; cam < cams; ++cam)
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const float* l = sem + (static_cast<size_t>(cam) * HW + static_cast<size_t>(y) * W + x) * kSemClasses;
        const int k = static_cast<int>(std::max_element(l, l + kSemClasses) - l);
        std::memcpy(g.at(cam, y, x), kClassColours[k], 3);
      }
  if (!(s = write_png(prefix + "_semantics.png", g.W, g.H, 3, g.px.data())).ok()) return s;
  // Occupancy from above: [X][Y][Z][18], up = +x, left = +y; the highest voxel whose class is
  // not 0 (empty) or 17 (noise) gives the colour (docs/model.md §7, class indices).
  const float* occ = d.output(Decoder::kOutOccupancy).f32();
  const size_t X = c.occ_grid[0], Y = c.occ_grid[1], Z = c.occ_grid[2];
  std::vector<uint8_t> top(X * Y * 3, 0);
  for (size_t ix = 0; ix < X; ++ix)
    for (size_t iy = 0; iy < Y; ++iy)
      for (size_t iz = Z; iz-- > 0;) {
        const float* l = occ + ((ix * Y + iy) * Z + iz) * kOccClasses;
        const int k = static_cast<int>(std::max_element(l, l + kOccClasses) - l);
        if (k == 0 || k == static_cast<int>(kOccClasses) - 1) continue;
        std::memcpy(&top[((X - 1 - ix) * Y + (Y - 1 - iy)) * 3], kClassColours[k], 3);
        break;
      }
  return write_png(prefix + "_occupancy.png", static_cast<int>(Y), static_cast<int>(X), 3, top.data());
}

// Per-node seconds of one frame, from the decoder's node hook.
struct NodeTimes {
  std::vector<double> seconds;
  double start = 0;
};
void time_node(void* ctx, int node, bool end) {
  NodeTimes* t = static_cast<NodeTimes*>(ctx);
  if (!end) t->start = now_seconds();
  else if (node >= 0 && static_cast<size_t>(node) < t->seconds.size()) t->seconds[node] += now_seconds() - t->start;
}


struct Args {
  std::string rig_path = default_rig_path(), preset, model_path, mask_path, in_path, out_path, views, kernels = "auto";
  bool cells = false, keep = false;
  int scale = 0, tile = 64, frames = 1, threads = 1;
  uint32_t camera_valid = 0xffffffffu;  // all (Pipeline::run's default)
  bool camera_valid_given = false;
};

int parse_args(int argc, char** argv, Args* a) {
  Cli cli("dt-vis", "Pictures and outputs of the decoder (full mode): the BEV visibility mask, decoded views.");
  cli.rig(&a->rig_path);
  const CliOpt p = cli.choice("--preset", &a->preset, {"tiny", "ecu", "paper"}, "a preset's config (for --mask)");
  const CliOpt m = cli.model(&a->model_path, "the model (config and weights)");
  const CliOpt k = cli.output_file("--mask", &a->mask_path, "MASK.png", "write the BEV visibility mask");
  cli.flag("--cells", &a->cells, "the mask per BEV cell instead of per scene token");
  cli.number("--scale", &a->scale, 0, 64, "pixels per mask cell (0: about 512 px wide)");
  const CliOpt in = cli.inputs(&a->in_path, "run full mode on this input frame set");
  cli.out(&a->out_path, "OUT.safetensors", "with --inputs: the decoder's outputs");
  cli.text("--views", &a->views, "PREFIX", "with --inputs: PREFIX_{input,rgb,depth,semantics,occupancy}.png");
  cli.flag("--keep-stages", &a->keep, "with -o: the tokenizer's stage outputs too");
  cli.number("--tile", &a->tile, 1, 1024, "attention tile (tokens)");
  cli.number("--frames", &a->frames, 1, 100000, "frames to run (the median time is printed)");
  cli.threads(&a->threads);
  cli.kernels(&a->kernels);
  const CliOpt cv = cli.mask("--camera-valid", &a->camera_valid, (1u << kMaxCams) - 1,
                             "with --inputs: cameras that delivered the frame, bit c = camera c (e.g. 0x3b)");
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  a->camera_valid_given = cv.given();
  if (p.given() == m.given() || (!k.given() && !in.given())) {
    std::fprintf(stderr, "dt-vis: give one of --preset / --model, and --mask and/or --inputs (see --help)\n");
    return kExitUsage;
  }
  if (in.given() && !m.given()) {
    std::fprintf(stderr, "dt-vis: --inputs needs --model (the weights)\n");
    return kExitUsage;
  }
  return kCliContinue;
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  if (const int rc = parse_args(argc, argv, &a); rc != kCliContinue) return rc;
  const std::string &rig_path = a.rig_path, &preset = a.preset, &model_path = a.model_path, &mask_path = a.mask_path;
  const std::string &in_path = a.in_path, &out_path = a.out_path, &views = a.views;
  const bool cells = a.cells, keep = a.keep;
  const int scale = a.scale, tile = a.tile, frames = a.frames;
  Rig rig;
  Status s = load_rig_file(rig_path, &rig);
  if (!s.ok()) return fail(s);
  HostModel model;
  ModelConfig cfg;
  if (!model_path.empty()) {
    if (!(s = load_model(model_path, &model)).ok()) return fail(s);
    cfg = model.file.config;
  } else {
    preset_config(preset.c_str(), &cfg);
  }
  if (rig.n_cams != cfg.n_cams)
    return fail(make_status(StatusCode::kBadRig, "rig '%s' has %u cameras, the model expects %u", rig.name, rig.n_cams,
                            cfg.n_cams));
  if (!mask_path.empty() && write_mask(cfg, rig, mask_path, cells, scale) != 0) return 1;
  if (in_path.empty()) return 0;

  // Full mode on the input frame set.
  if (a.camera_valid_given && !(s = check_camera_valid(a.camera_valid, cfg)).ok()) return fail(s);
  ThreadPool pool(a.threads);
  PipelineOptions opts;
  opts.mode = RunMode::kFull;
  opts.parallel = pool.parallel();
  opts.kernels = a.kernels.c_str();
  opts.keep_stages = keep;
  opts.decoder.attn_tile = tile;
  NodeTimes node_times;
  opts.decoder.node_hook = &time_node;
  opts.decoder.node_hook_ctx = &node_times;
  HostPipeline hp;
  if (!(s = make_pipeline(model.file, rig, opts, &hp)).ok()) return fail(s);
  Pipeline* pipe = hp.pipe.get();
  const TensorView input = pipe->input();
  if (!(s = load_input_images(in_path, input)).ok()) return fail(s);
  const std::vector<float> frame(input.f32(), input.f32() + input.numel());
  std::vector<double> times;
  std::map<std::string, std::vector<double>> parts;  // per decoder node kind: seconds per frame
  for (int f = 0; f < frames; ++f) {
    std::memcpy(input.data, frame.data(), input.nbytes());
    node_times.seconds.assign(static_cast<size_t>(pipe->decoder().node_count()), 0.0);
    const double t0 = now_seconds();
    if (!(s = pipe->run(a.camera_valid)).ok()) return fail(s);
    times.push_back(now_seconds() - t0);
    std::map<std::string, double> frame_parts;
    for (int n = 0; n < pipe->decoder().node_count(); ++n) frame_parts[pipe->decoder().node_kind(n)] += node_times.seconds[n];
    for (const auto& kv : frame_parts) parts[kv.first].push_back(kv.second);
  }
  std::sort(times.begin(), times.end());
  for (auto& kv : parts) std::sort(kv.second.begin(), kv.second.end());
  const DecoderTiles& t = pipe->decoder().tiles();
  const double pairs = static_cast<double>(t.n_tokens) * t.n_tokens;
  std::printf("dt-vis: %s preset, full mode, arena %zu bytes (%.1f MiB), %d tokens, %d tiles (%d groups), "
              "skipped %.1f%% of tile pairs / %.1f%% of token pairs, frame %.3f s (median of %d)\n",
              cfg.preset, hp.arena.size(), static_cast<double>(hp.arena.size()) / (1024.0 * 1024.0), t.n_tokens, t.n_tiles,
              t.n_groups, 100.0 * static_cast<double>(t.tiles[0]) / (static_cast<double>(t.n_tiles) * t.n_tiles),
              100.0 * static_cast<double>(t.pairs[0]) / pairs, times[times.size() / 2], frames);
  std::printf("dt-vis: decoder parts (median s):");
  for (const char* k : {"block", "occ_head", "rgb_head", "depth_head", "sem_head"})
    if (parts.count(k)) std::printf(" %s %.3f", k, parts[k][parts[k].size() / 2]);
  std::printf(" (kernels %s)\n", pipe->decoder().kernel_name());

  if (!out_path.empty()) {
    SafetensorsWriter w;
    auto add = [&](const char* name, const TensorView& v) {
      w.add(name, DType::kF32, std::vector<int64_t>(v.shape, v.shape + v.ndim), v.data, v.nbytes());
    };
    bool has_tokens = false;
    if (keep)
      for (int i = 0; i < pipe->tokenizer().stage_count(); ++i) {
        add(pipe->tokenizer().stage_name(i), pipe->tokenizer().stage(i));
        has_tokens = has_tokens || std::strcmp(pipe->tokenizer().stage_name(i), "scene_tokens") == 0;
      }
    if (!has_tokens) add("scene_tokens", pipe->scene_tokens());
    const Decoder& d = pipe->decoder();
    for (int i = 0; i < d.stage_count(); ++i) add(d.stage_name(i), d.stage(i));
    std::vector<float> vis(static_cast<size_t>(cfg.n_cams) * kTokGrid * kTokGrid);
    for (size_t i = 0; i < vis.size(); ++i) vis[i] = d.token_visibility()[i] ? 1.0f : 0.0f;
    w.add("decoder.token_vis", DType::kF32, {cfg.n_cams, kTokGrid, kTokGrid}, vis.data(), vis.size() * sizeof(float));
    if (!(s = w.write(out_path)).ok()) return fail(s);
    std::printf("dt-vis: outputs -> %s\n", out_path.c_str());
  }
  if (!views.empty()) {
    if (!(s = write_all_views(*pipe, cfg, frame, views)).ok()) return fail(s);
    std::printf("dt-vis: views -> %s_{input,rgb,depth,semantics,occupancy}.png\n", views.c_str());
  }
  return 0;
}
