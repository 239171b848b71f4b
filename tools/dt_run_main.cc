// dt-run: runs the tokenizer on an input frame set and writes every stage output.
//   dt-run --model M.dtm [--rig RIG.json] --inputs IN.safetensors -o STAGES.safetensors
//          [--kernels auto|NAME] [--threads N] [--camera-valid MASK]
// IN holds `images` [n_cams, 3, H, W]; STAGES holds the tensors of docs/model.md "Stage
// outputs". --kernels NAME runs on that set instead of the best one (fails if this CPU lacks
// it; runtime/kernels/dispatch.h). `dt-run --version` prints the kernel sets this build and
// CPU run and the one auto picks. --camera-valid runs the frame as if only the cameras of
// MASK (bit c: camera c, decimal or 0x hex) had delivered it: Tokenizer::run(camera_valid),
// the case the dropped-camera golden (tests/golden/run_golden_dropped.sh) compares with the
// reference's --camera-valid.
#include <cstdio>
#include <cstring>
#include <string>

#include "host/cli.h"
#include "host/rig_file.h"
#include "host/safetensors.h"
#include "runtime/kernels/dispatch.h"
#include "host/host_runtime.h"
#include "host/thread_pool.h"

using namespace dtrt;

static int fail(const Status& s) {
  std::fprintf(stderr, "dt-run: %s\n", s.message);
  return 1;
}

int main(int argc, char** argv) {
  Cli cli("dt-run", "Runs the tokenizer on an input frame set and writes every stage output.");
  std::string model_path, rig_path = default_rig_path(), in_path, out_path, kernels = "auto";
  int threads = 1;
  uint32_t camera_valid = 0xffffffffu;  // all (Pipeline::run's default)
  cli.model(&model_path).required();
  cli.rig(&rig_path);
  cli.inputs(&in_path).required();
  cli.out(&out_path, "STAGES.safetensors", "every stage output (docs/model.md)").required();
  cli.kernels(&kernels);
  cli.threads(&threads);
  const CliOpt cv = cli.mask("--camera-valid", &camera_valid, (1u << kMaxCams) - 1,
                             "cameras that delivered the frame, bit c = camera c (e.g. 0x3b: camera 2 dropped)");
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  HostModel model;
  Status s = load_model(model_path, &model);
  if (!s.ok()) return fail(s);
  Rig rig;
  if (!(s = load_rig_file(rig_path, &rig)).ok() || !(s = check_rig_for_model(rig, model.file.config)).ok())
    return fail(s);
  if (cv.given() && !(s = check_camera_valid(camera_valid, model.file.config)).ok()) return fail(s);
  ThreadPool pool(threads);
  PipelineOptions opts;
  opts.keep_stages = true;
  opts.kernels = kernels.c_str();
  opts.parallel = pool.parallel();
  HostPipeline hp;
  if (!(s = make_pipeline(model.file, rig, opts, &hp)).ok()) return fail(s);
  if (!(s = load_input_images(in_path, hp.pipe->input())).ok()) return fail(s);
  const double t0 = now_seconds();
  if (!(s = hp.pipe->run(camera_valid)).ok()) return fail(s);
  const double t1 = now_seconds();
  const Tokenizer& tok = hp.pipe->tokenizer();
  SafetensorsWriter w;
  for (int i = 0; i < tok.stage_count(); ++i) {
    const TensorView v = tok.stage(i);
    w.add(tok.stage_name(i), DType::kF32, std::vector<int64_t>(v.shape, v.shape + v.ndim), v.data, v.nbytes());
  }
  if (!(s = w.write(out_path)).ok()) return fail(s);
  char valid[32] = "";
  if (cv.given()) std::snprintf(valid, sizeof valid, ", camera_valid 0x%x", camera_valid);
  std::printf("dt-run: %s preset, %d stages, %.3f s, arena %zu bytes, kernels %s%s -> %s\n", model.file.config.preset,
              tok.stage_count(), t1 - t0, hp.arena.size(), tok.kernel_name(), valid, out_path.c_str());
  return kExitOk;
}
