#include "host/task_eval.h"

#include <dirent.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>

#include "host/host_runtime.h"
#include "host/json.h"
#include "host/output_file.h"
#include "host/regular_file.h"
#include "host/rig_file.h"
#include "host/safetensors.h"
#include "runtime/graph/pipeline.h"

namespace dtrt {

namespace {

Status tensor_into(const SafetensorsFile& f, const std::string& path, const char* name, DType dt,
                   const std::vector<int64_t>& shape, void* out) {
  const SafeTensor* t = f.find(name);
  if (!t || t->dtype != dt || t->shape != shape)
    return make_status(StatusCode::kShapeMismatch, "%s: tensor '%s' missing or not the model's shape", path.c_str(), name);
  std::memcpy(out, t->data, t->nbytes);
  return Status::Ok();
}

std::string precision_of(const ModelFile& m) {
  bool bf16 = false;
  for (uint32_t i = 0; i < m.n_tensors; ++i) {
    if (m.table[i].dtype == static_cast<uint32_t>(DType::kI8)) return "int8";
    bf16 = bf16 || m.table[i].dtype == static_cast<uint32_t>(DType::kBF16);
  }
  return bf16 ? "bf16" : "fp32";
}

// The occupancy ground truth lines up voxel for voxel with the model's head (dt-synth writes
// the preset's occ_grid by default).
size_t grid_voxels(const ModelConfig& c) { return size_t{c.occ_grid[0]} * c.occ_grid[1] * c.occ_grid[2]; }

// Trivial predictors from the training split: the mean image, one constant depth (the median
// of valid depths), the majority label of each pixel and the majority class of each voxel.
struct Baselines {
  std::vector<float> mean_image;  // [n][h][w][3] normalised
  float depth = 0;
  std::vector<uint8_t> pixel_major, voxel_major;
};

Status make_baselines(const std::vector<std::string>& train, const ModelConfig& cfg, Baselines* b) {
  const uint32_t n = cfg.n_cams, h = cfg.img_h, w = cfg.img_w;
  const size_t voxels = grid_voxels(cfg);
  const size_t plane = static_cast<size_t>(h) * w, pix = n * plane;
  std::vector<double> sum(pix * 3, 0.0);
  std::vector<uint64_t> depth_hist(8001, 0);  // 1 cm bins to 80 m
  std::vector<uint32_t> sem_count(pix * kTaskClasses, 0);
  std::vector<uint16_t> occ_count(voxels * kTaskClasses, 0);
  EvalSample s;
  for (const std::string& p : train) {
    DTRT_RETURN_IF_ERROR(load_eval_sample(p, cfg, &s));
    for (uint32_t c = 0; c < n; ++c)
      for (int ch = 0; ch < 3; ++ch)
        for (size_t i = 0; i < plane; ++i) sum[(c * plane + i) * 3 + ch] += s.images[(c * 3 + ch) * plane + i];
    for (size_t i = 0; i < pix; ++i) {
      if (s.depth[i] > 0 && s.depth[i] <= kMaxEvalDepth) ++depth_hist[static_cast<size_t>(s.depth[i] * 100.0)];
      if (s.semantics[i] < kTaskClasses) ++sem_count[i * kTaskClasses + s.semantics[i]];
    }
    for (size_t v = 0; v < voxels; ++v)
      if (s.occupancy[v] < kTaskClasses) ++occ_count[v * kTaskClasses + s.occupancy[v]];
  }
  b->mean_image.resize(pix * 3);
  for (size_t i = 0; i < sum.size(); ++i) b->mean_image[i] = static_cast<float>(sum[i] / train.size());
  uint64_t total = 0, acc = 0;
  for (uint64_t c : depth_hist) total += c;
  for (size_t i = 0; i < depth_hist.size() && total; ++i)
    if ((acc += depth_hist[i]) * 2 >= total) {
      b->depth = static_cast<float>((i + 0.5) / 100.0);
      break;
    }
  auto major = [](const auto* counts, int k) {
    int best = 0;
    for (int c = 1; c < k; ++c)
      if (counts[c] > counts[best]) best = c;
    return static_cast<uint8_t>(best);
  };
  b->pixel_major.resize(pix);
  for (size_t i = 0; i < pix; ++i) b->pixel_major[i] = major(&sem_count[i * kTaskClasses], kTaskClasses);
  b->voxel_major.resize(voxels);
  for (size_t v = 0; v < voxels; ++v) b->voxel_major[v] = major(&occ_count[v * kTaskClasses], kTaskClasses);
  return Status::Ok();
}

std::string stem(const std::string& p) {
  const size_t a = p.find_last_of('/') == std::string::npos ? 0 : p.find_last_of('/') + 1;
  const size_t b = p.rfind('.');
  return p.substr(a, b == std::string::npos || b < a ? std::string::npos : b - a);
}

// The "rows" array of a JSON file made by tools/train/evaluate.py, as text (one object each).
Status read_rows(const std::string& path, std::vector<std::string>* rows) {
  std::string t;
  DTRT_RETURN_IF_ERROR(read_regular_file(path, &t));
  const size_t a = t.find("\"rows\"");
  size_t i = a == std::string::npos ? a : t.find('[', a);
  if (i == std::string::npos) return make_status(StatusCode::kInvalidArgument, "%s: no \"rows\" array", path.c_str());
  int depth = 0;
  size_t start = 0;
  for (++i; i < t.size(); ++i) {
    if (t[i] == '{' && depth++ == 0) start = i;
    else if (t[i] == '}' && --depth == 0) rows->push_back(t.substr(start, i - start + 1));
    else if (t[i] == ']' && depth == 0) return Status::Ok();
  }
  return make_status(StatusCode::kInvalidArgument, "%s: unterminated \"rows\" array", path.c_str());
}

void print_row(const std::string& name, const std::string& prec, const TaskMetrics& m) {
  std::printf("  %-28s %-5s PSNR %6.2f dB  SSIM %.3f  AbsRel %.3f  d1 %.3f  sem mIoU %5.2f  occ IoU %5.2f  mIoU %5.2f\n",
              name.c_str(), prec.c_str(), m.psnr, m.ssim, m.absrel, m.delta1, m.sem_miou, m.occ_iou, m.occ_miou);
}

}  // namespace

Status load_eval_sample(const std::string& path, const ModelConfig& cfg, EvalSample* s) {
  SafetensorsFile f;
  DTRT_RETURN_IF_ERROR(f.open(path));
  const int64_t N = cfg.n_cams, H = cfg.img_h, W = cfg.img_w;
  const std::vector<int64_t> grid = {cfg.occ_grid[0], cfg.occ_grid[1], cfg.occ_grid[2]};
  const size_t voxels = grid_voxels(cfg);
  s->images.resize(static_cast<size_t>(N * 3 * H * W));
  s->depth.resize(static_cast<size_t>(N * H * W));
  s->semantics.resize(static_cast<size_t>(N * H * W));
  s->occupancy.resize(voxels);
  s->visibility.resize(voxels);
  DTRT_RETURN_IF_ERROR(tensor_into(f, path, "images", DType::kF32, {N, 3, H, W}, s->images.data()));
  DTRT_RETURN_IF_ERROR(tensor_into(f, path, "depth", DType::kF32, {N, H, W}, s->depth.data()));
  DTRT_RETURN_IF_ERROR(tensor_into(f, path, "semantics", DType::kU8, {N, H, W}, s->semantics.data()));
  DTRT_RETURN_IF_ERROR(tensor_into(f, path, "occupancy", DType::kU8, grid, s->occupancy.data()));
  DTRT_RETURN_IF_ERROR(tensor_into(f, path, "visibility", DType::kU8, grid, s->visibility.data()));
  return Status::Ok();
}

Status list_samples(const std::string& dir, size_t limit, std::vector<std::string>* out) {
  DIR* d = opendir(dir.c_str());
  if (!d) return make_status(StatusCode::kIoError, "cannot open directory %s", dir.c_str());
  std::vector<std::string> names;
  for (dirent* e; (e = readdir(d)) != nullptr;) {
    const std::string n = e->d_name;
    const std::string ext = ".safetensors";
    if (n.size() > ext.size() && n.compare(n.size() - ext.size(), ext.size(), ext) == 0) names.push_back(dir + "/" + n);
  }
  closedir(d);
  std::sort(names.begin(), names.end());
  if (limit && names.size() > limit) names.resize(limit);
  if (names.empty()) return make_status(StatusCode::kInvalidArgument, "no .safetensors samples in %s", dir.c_str());
  *out = names;
  return Status::Ok();
}

Status evaluate_model_tasks(const std::string& model_path, const Rig& rig, const std::vector<std::string>& samples,
                            TaskMetrics* out, std::string* precision) {
  HostModel model;
  DTRT_RETURN_IF_ERROR(load_model(model_path, &model));
  const ModelConfig& cfg = model.file.config;
  *precision = precision_of(model.file);
  PipelineOptions opts;
  opts.mode = RunMode::kFull;
  HostPipeline hp;
  DTRT_RETURN_IF_ERROR(make_pipeline(model.file, rig, opts, &hp));
  Pipeline* pipe = hp.pipe.get();
  const uint32_t n = cfg.n_cams, h = cfg.img_h, w = cfg.img_w;
  const size_t pix = static_cast<size_t>(n) * h * w;
  TaskAccumulator acc;
  EvalSample s;
  const size_t voxels = grid_voxels(cfg);
  std::vector<uint8_t> sem(pix), occ(voxels);
  for (const std::string& p : samples) {
    DTRT_RETURN_IF_ERROR(load_eval_sample(p, cfg, &s));
    std::memcpy(pipe->input().data, s.images.data(), pipe->input().nbytes());
    DTRT_RETURN_IF_ERROR(pipe->run());
    const Decoder& d = pipe->decoder();
    const TensorView o = d.output(Decoder::kOutOccupancy), se = d.output(Decoder::kOutSemantics);
    if (o.numel() != static_cast<int64_t>(voxels) * kOccLogits || se.numel() != static_cast<int64_t>(pix) * 17)
      return make_status(StatusCode::kShapeMismatch, "%s: the heads' outputs are not [%u,%u,%u,18] and [n,h,w,17]",
                         model_path.c_str(), cfg.occ_grid[0], cfg.occ_grid[1], cfg.occ_grid[2]);
    acc.add_rgb(d.output(Decoder::kOutRgb).f32(), s.images.data(), static_cast<int>(n), static_cast<int>(h),
                static_cast<int>(w));
    acc.add_depth(d.output(Decoder::kOutDepth).f32(), s.depth.data(), pix);
    argmax_labels(se.f32(), pix, 17, sem.data());
    acc.add_semantics(sem.data(), s.semantics.data(), pix);
    argmax_labels(o.f32(), voxels, kOccLogits, occ.data());
    acc.add_occupancy(occ.data(), s.occupancy.data(), s.visibility.data(), voxels);
  }
  *out = acc.result();
  return Status::Ok();
}

int run_task_eval(const TaskEvalArgs& a) {
  const std::string& data = a.data;
  const std::vector<std::string>& models = a.models;
  const std::vector<std::string>& names = a.names;
  auto fail = [](const Status& s) {
    std::fprintf(stderr, "dt-accuracy: %s\n", s.message);
    return 1;
  };
  Rig rig;
  Status st = load_rig_file(a.rig_path, &rig);
  std::vector<std::string> held, train;
  if (st.ok()) st = list_samples(data + "/heldout", a.scenes, &held);
  if (!st.ok()) return fail(st);
  std::vector<std::string> out_rows;
  std::printf("dt-accuracy --tasks: %zu held-out scene(s) from %s\n", held.size(), data.c_str());
  ModelConfig cfg{};
  bool have_cfg = false;
  for (size_t i = 0; i < models.size(); ++i) {
    TaskMetrics m;
    std::string prec;
    const double t0 = now_seconds();
    if (!(st = evaluate_model_tasks(models[i], rig, held, &m, &prec)).ok()) return fail(st);
    const std::string name = i < names.size() ? names[i] : stem(models[i]);
    print_row(name, prec, m);
    std::printf("    (%.2f s per scene)\n", (now_seconds() - t0) / held.size());
    out_rows.push_back("{\"name\": " + json_quote(name) + ", \"precision\": " + json_quote(prec) +
                       ", \"runtime\": \"c++\", \"model\": " + json_quote(models[i]) + ", " +
                       task_metrics_json(m) + "}");
    if (!have_cfg) {
      HostModel hm;
      if (load_model(models[i], &hm).ok()) cfg = hm.file.config, have_cfg = true;
    }
  }
  for (const std::string& r : a.rows_files)
    if (!(st = read_rows(r, &out_rows)).ok()) return fail(st);
  std::string baselines = "{}";
  if (a.baseline_scenes && have_cfg) {
    if (!(st = list_samples(data + "/train", a.baseline_scenes, &train)).ok()) return fail(st);
    Baselines b;
    if (!(st = make_baselines(train, cfg, &b)).ok()) return fail(st);
    const size_t voxels = grid_voxels(cfg);
    TaskAccumulator trivial, global;
    EvalSample s;
    const size_t pix = static_cast<size_t>(cfg.n_cams) * cfg.img_h * cfg.img_w;
    std::vector<float> depth(pix, b.depth);
    const std::vector<uint8_t> empty(voxels, 0);
    for (const std::string& p : held) {
      if (!(st = load_eval_sample(p, cfg, &s)).ok()) return fail(st);
      trivial.add_rgb(b.mean_image.data(), s.images.data(), static_cast<int>(cfg.n_cams), static_cast<int>(cfg.img_h),
                      static_cast<int>(cfg.img_w));
      trivial.add_depth(depth.data(), s.depth.data(), pix);
      trivial.add_semantics(b.pixel_major.data(), s.semantics.data(), pix);
      trivial.add_occupancy(b.voxel_major.data(), s.occupancy.data(), s.visibility.data(), voxels);
      global.add_occupancy(empty.data(), s.occupancy.data(), s.visibility.data(), voxels);
    }
    const TaskMetrics t = trivial.result(), g = global.result();
    char buf[1024];
    std::snprintf(buf, sizeof buf,
                  "{\"train_scenes\": %zu, \"mean_image\": {\"psnr\": %.6f, \"ssim\": %.6f}, "
                  "\"constant_depth\": {\"depth_m\": %.3f, \"absrel\": %.6f, \"delta1\": %.6f}, "
                  "\"majority_label_per_pixel\": {\"sem_miou\": %.6f}, "
                  "\"majority_class_per_voxel\": {\"occ_iou\": %.6f, \"occ_miou\": %.6f}, "
                  "\"majority_class_global\": {\"occ_iou\": %.6f, \"occ_miou\": %.6f}}",
                  train.size(), t.psnr, t.ssim, b.depth, t.absrel, t.delta1, std::isnan(t.sem_miou) ? 0.0 : t.sem_miou,
                  t.occ_iou, std::isnan(t.occ_miou) ? 0.0 : t.occ_miou, g.occ_iou,
                  std::isnan(g.occ_miou) ? 0.0 : g.occ_miou);
    baselines = buf;
    std::printf("baselines (from %zu training scenes): mean image PSNR %.2f dB SSIM %.3f; constant depth %.1f m AbsRel "
                "%.3f d1 %.3f; majority label per pixel sem mIoU %.2f; majority class per voxel occ IoU %.2f mIoU %.2f; "
                "all free occ IoU %.2f\n",
                train.size(), t.psnr, t.ssim, b.depth, t.absrel, t.delta1, t.sem_miou, t.occ_iou, t.occ_miou, g.occ_iou);
  }
  if (!a.json_path.empty()) {
    std::string j = "{\"rows\": [";
    for (size_t i = 0; i < out_rows.size(); ++i) j += (i ? ",\n  " : "\n  ") + out_rows[i];
    j += "],\n \"baselines\": " + baselines + ",\n \"scenes\": " + std::to_string(held.size()) + "}\n";
    if (!(st = write_whole_file(a.json_path, j)).ok()) return fail(st);
    std::printf("dt-accuracy: wrote %s\n", a.json_path.c_str());
  }
  return 0;
}

}  // namespace dtrt
