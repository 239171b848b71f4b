#include "firmware/drivetok_setup.h"

#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>

#include "firmware/camera_registry.h"
#include "host/rig_file.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {

void Drivetok::stop_all() {
  for (CameraChain& c : cams) c.stop();
  for (auto& s : sinks) s->close();
}

Status for_camera(const Status& s, uint32_t c, const char* name) {
  const char* msg = s.message;
  const char* code = status_code_name(s.code);
  const size_t n = std::strlen(code);
  if (std::strncmp(msg, code, n) == 0 && msg[n] == ':' && msg[n + 1] == ' ') msg += n + 2;
  return make_status(s.code, "camera %u (%s): %s", c, name, msg);
}

namespace {

Status load_model_and_rig(const DrivetokArgs& a, Drivetok* d) {
  DTRT_RETURN_IF_ERROR(load_model(a.model, &d->model));
  std::vector<std::string> warnings;
  DTRT_RETURN_IF_ERROR(load_rig_file(a.rig, &d->rig, &warnings));
  for (const std::string& w : warnings) std::fprintf(stderr, "drivetok: warning: rig %s: %s\n", a.rig.c_str(), w.c_str());
  for (uint32_t c = 0; c < d->rig.n_cams; ++c) d->labels.push_back(printable_name(d->rig.cams[c].name));
  const ModelConfig& cfg = d->cfg();
  if (d->rig.n_cams != cfg.n_cams)
    return make_status(StatusCode::kBadRig, "rig %s has %u cameras, the model expects %u", d->rig.name, d->rig.n_cams,
                       cfg.n_cams);
  DTRT_RETURN_IF_ERROR(check_rig_sees_bev(cfg, d->rig));
  if (a.cams.size() > d->rig.n_cams)
    return make_status(StatusCode::kInvalidArgument, "%zu --cam options for a rig of %u cameras", a.cams.size(),
                       d->rig.n_cams);
  std::printf("drivetok: model %s (%u cameras, input %ux%u), rig %s, %s mode\n", cfg.preset, cfg.n_cams, cfg.img_w,
              cfg.img_h, d->rig.name, run_mode_name(a.mode));
  return Status::Ok();
}

// Every camera's spec: its --cam, else the rig's "source", else synthetic. All are parsed
// before any device is opened, so that a typo fails first.
Status parse_specs(const DrivetokArgs& a, const Rig& rig, CameraSpec* specs) {
  for (uint32_t c = 0; c < rig.n_cams; ++c) {
    const char* text = c < a.cams.size() ? a.cams[c].c_str() : (rig.cams[c].source[0] ? rig.cams[c].source : "synthetic");
    const Status s = parse_camera_spec(text, &specs[c]);
    if (!s.ok()) return for_camera(s, c, printable_name(rig.cams[c].name).c_str());
    if (spec_takes(specs[c], "seed") && !specs[c].have_seed) specs[c].seed = a.seed, specs[c].have_seed = true;
  }
  return Status::Ok();
}

void describe_camera(const Drivetok& d, uint32_t c) {
  const CameraChain& cam = d.cams[c];
  const RigCamera& rc = d.rig.cams[c];
  const RigCamera& mc = d.model_rig.cams[c];
  const ResizeCrop& g = cam.geometry();
  char desc[256];
  cam.source()->describe(desc, sizeof desc);
  std::printf("drivetok: camera %u %s: %s\n", c, d.label(c), desc);
  std::printf("drivetok:   -> resize %ux%u, crop %ux%u at (%u, %u), %s kernel; K at the model input: fx %.2f fy %.2f "
              "cx %.2f cy %.2f\n", g.resized_w, g.resized_h, d.cfg().img_w, d.cfg().img_h, g.crop_x, g.crop_y,
              cam.kernel(), mc.K[0], mc.K[4], mc.K[2], mc.K[5]);
  if (cam.aspect_differs(rc)) {
    const ImageLayout& l = cam.source()->layout();
    std::printf("drivetok:   warning: the stream's aspect %.3f differs from the rig image's %.3f (%ux%u): K is "
                "rescaled per axis; give the rig the camera's own image size\n",
                static_cast<double>(l.width) / l.height, static_cast<double>(rc.width) / rc.height, rc.width, rc.height);
  }
}

// Live unless every camera replays a recording (or every one is synthetic).
TokenSource source_of(const CameraSpec* specs, uint32_t n) {
  uint32_t replay = 0, synthetic = 0;
  for (uint32_t c = 0; c < n; ++c) {
    replay += std::strcmp(specs[c].kind->name, "replay") == 0;
    synthetic += std::strcmp(specs[c].kind->name, "synthetic") == 0;
  }
  return replay == n ? TokenSource::kRecording : synthetic == n ? TokenSource::kSynthetic : TokenSource::kLive;
}

Status set_up_cameras(const DrivetokArgs& a, const DrivetokHooks* hooks, Drivetok* d) {
  CameraSpec specs[kMaxCams];
  DTRT_RETURN_IF_ERROR(parse_specs(a, d->rig, specs));
  d->prov.source = static_cast<uint32_t>(source_of(specs, d->n_cams()));
  d->model_rig = d->rig;
  d->cams.resize(d->n_cams());
  for (uint32_t c = 0; c < d->n_cams(); ++c) {
    CameraContext ctx;
    ctx.cam = d->rig.cams[c];
    ctx.model_w = d->cfg().img_w, ctx.model_h = d->cfg().img_h;
    ctx.v4l2 = hooks ? hooks->v4l2 : nullptr;
    const Status s = d->cams[c].set_up(specs[c], ctx, a.preprocess_name.c_str(), &d->model_rig.cams[c]);
    if (!s.ok()) return for_camera(s, c, d->label(c));
    if (hooks && hooks->wrap_source) hooks->wrap_source(hooks->ctx, c, d->cams[c].source_slot());
    describe_camera(*d, c);
  }
  return Status::Ok();
}

// The Pipeline on the rig as the model sees it, with a thread pool made here, once
// (outputs are bit-identical for any thread count).
Status set_up_pipeline(const DrivetokArgs& a, Drivetok* d) {
  const int n_threads = a.threads > 0 ? a.threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  d->pool = std::make_unique<ThreadPool>(n_threads);
  PipelineOptions opts;
  opts.mode = a.mode;
  opts.parallel = d->pool->parallel();
  opts.kernels = a.kernels.c_str();
  const double t0 = now_seconds();
  // A fixed --arena-bytes is used as given, as on an ECU: too small is a clear init error.
  DTRT_RETURN_IF_ERROR(make_pipeline(d->model.file, d->model_rig, opts, &d->pipe, a.arena_bytes));
  d->init_s = now_seconds() - t0;
  // What every published set's provenance shares: the model file and the rig it runs on.
  model_file_sha256(d->model.file, d->prov.model_sha256);
  d->prov.precision = static_cast<uint32_t>(model_precision(d->model.file));
  rig_sha256(d->model_rig, d->prov.rig_sha256);
  d->prov.clock = static_cast<uint32_t>(TokenClock::kMonotonic);
  set_provenance_cameras(&d->prov, d->model_rig);
  std::printf("drivetok: kernels %s, %d thread(s)\n", d->pipe.pipe->tokenizer().kernel_name(), d->pool->size());
  return Status::Ok();
}

Status open_sinks(const DrivetokArgs& a, const DrivetokHooks* hooks, Drivetok* d) {
  if (!a.out_file.empty() || !a.out_dir.empty()) {
    auto fs = std::make_unique<FileSink>();
    DTRT_RETURN_IF_ERROR(fs->open(a.out_file.c_str(), a.out_dir.c_str()));
    d->file_sink = fs.get();
    d->sinks.push_back(std::move(fs));
  }
  d->proto.channels = d->cfg().c_tok;
  if (!a.shm.empty()) {
    auto ring = std::make_unique<ShmRingSink>();
    DTRT_RETURN_IF_ERROR(ring->open(a.shm.c_str(), a.shm_slots, token_payload_bytes(d->proto)));
    d->sinks.push_back(std::move(ring));
  }
  if (!a.record.empty()) {
    struct stat st;
    if (::stat(a.record.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
      return make_status(StatusCode::kIoError, "--record %s: not a directory", a.record.c_str());
    for (uint32_t c = 0; c < d->n_cams(); ++c)
      if (!is_safe_file_name(d->rig.cams[c].name))
        return make_status(StatusCode::kInvalidArgument, "--record: camera %u's name \"%s\" is not a safe file name "
                           "(letters, digits, '.', '_', '-', not starting with '.'): rename it in the rig", c, d->label(c));
    for (uint32_t c = 0; c < d->n_cams(); ++c)
      DTRT_RETURN_IF_ERROR(d->cams[c].record_to((a.record + "/" + d->rig.cams[c].name + ".dtraw").c_str()));
  }
  if (hooks && hooks->wrap_sink)
    for (auto& sk : d->sinks) hooks->wrap_sink(hooks->ctx, &sk);
  d->sink_retry.assign(d->sinks.size(), SinkRetry());
  for (auto& sk : d->sinks) {
    char desc[256];
    sk->describe(desc, sizeof desc);
    std::printf("drivetok: sink %s\n", desc);
  }
  return Status::Ok();
}

// Every source streaming and the frame sync over them; from here on nothing allocates.
Status start_streaming(const DrivetokArgs& a, Drivetok* d) {
  CameraSource* srcs[kMaxCams];
  for (uint32_t c = 0; c < d->n_cams(); ++c) {
    const Status s = d->cams[c].source()->start();
    if (!s.ok()) return for_camera(s, c, d->label(c));
    srcs[c] = d->cams[c].source();
  }
  SyncOptions so;
  so.window_ns = static_cast<uint64_t>(a.window_ms * 1e6);
  so.deadline_ns = static_cast<uint64_t>(a.deadline_ms * 1e6);
  DTRT_RETURN_IF_ERROR(d->sync.init(srcs, d->n_cams(), so));
  std::printf("drivetok: frame sync: window %.1f ms, deadline %.1f ms; %s\n", a.window_ms, a.deadline_ms,
              a.frames ? "running" : "running until SIGINT/SIGTERM");
  std::fflush(stdout);
  return Status::Ok();
}

}  // namespace

Status set_up_drivetok(const DrivetokArgs& a, const DrivetokHooks* hooks, Drivetok* d) {
  DTRT_RETURN_IF_ERROR(load_model_and_rig(a, d));
  DTRT_RETURN_IF_ERROR(set_up_cameras(a, hooks, d));
  DTRT_RETURN_IF_ERROR(set_up_pipeline(a, d));
  DTRT_RETURN_IF_ERROR(open_sinks(a, hooks, d));
  return start_streaming(a, d);
}

}  // namespace dtrt
