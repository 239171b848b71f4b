#include "host/frame_tokenizer.h"

#include <cmath>
#include <cstring>

#include "host/provenance.h"
#include "host/rig_file.h"
#include "runtime/geometry/geometry.h"
#include "runtime/kernels/ref/preprocess.h"

namespace dtrt {

Status FrameTokenizer::open(const std::string& model_path, const Rig& rig, int threads, const std::string& kernels) {
  if (threads < 1 || threads > 256) return make_status(StatusCode::kInvalidArgument, "threads %d: want 1 ... 256", threads);
  DTRT_RETURN_IF_ERROR(load_model(model_path, &model_));
  DTRT_RETURN_IF_ERROR(validate_rig(rig));
  DTRT_RETURN_IF_ERROR(check_rig_for_model(rig, model_.file.config));
  model_file_sha256(model_.file, model_hash_);
  precision_ = model_precision(model_.file);
  rig_ = rig, kernels_ = kernels;
  pool_ = std::make_unique<ThreadPool>(threads);
  popts_.kernels = kernels_.c_str();
  popts_.parallel = pool_->parallel();
  const ModelConfig& c = model_.file.config;
  staging_.assign(static_cast<size_t>(c.n_cams) * 3 * c.img_h * c.img_w, 0.0f);
  pipe_.forget();
  return Status::Ok();
}

Status FrameTokenizer::run_pipeline(const float* input, float* tokens) {
  const TensorView in = pipe_.pipe()->input();
  std::memcpy(in.data, input, staging_.size() * sizeof(float));
  DTRT_RETURN_IF_ERROR(pipe_.pipe()->run());
  const TensorView t = pipe_.pipe()->scene_tokens();
  std::memcpy(tokens, t.f32(), token_floats() * sizeof(float));
  return Status::Ok();
}

Status FrameTokenizer::run(const float* input, float* tokens) {
  if (!model_.file.bytes || !input || !tokens) return make_status(StatusCode::kInvalidArgument, "tokenizer not open");
  DTRT_RETURN_IF_ERROR(pipe_.use(model_.file, rig_, popts_));  // the runtime scales K from the rig's image size to the input
  return run_pipeline(input, tokens);
}

Status FrameTokenizer::run_rgb(const RgbFrame* frames, size_t n, float* tokens) {
  const ModelConfig& c = model_.file.config;
  if (!model_.file.bytes || !tokens) return make_status(StatusCode::kInvalidArgument, "tokenizer not open");
  if (n != rig_.n_cams) return make_status(StatusCode::kInvalidArgument, "%zu images for a rig of %u cameras", n, rig_.n_cams);
  Rig model_rig = rig_;
  const size_t plane = size_t{3} * c.img_w * c.img_h;
  std::vector<uint8_t> mem(preprocess_plan_bytes(c.img_w, c.img_h));
  const char* kernels = kernels_ == "auto" ? nullptr : kernels_.c_str();
  for (size_t i = 0; i < n; ++i) {
    const RgbFrame& f = frames[i];
    RigCamera& cam = model_rig.cams[i];
    if (!f.rgb || f.width == 0 || f.height == 0)
      return make_status(StatusCode::kInvalidArgument, "camera %zu (%s): no image", i, printable_name(cam.name).c_str());
    ImageLayout layout;
    layout.format = PixelFormat::kRGB24;
    layout.width = f.width, layout.height = f.height, layout.stride[0] = f.width * 3;
    ResizeCrop geom;
    DTRT_RETURN_IF_ERROR(plan_resize_crop(f.width, f.height, c.img_w, c.img_h, &geom));
    PreprocessPlan plan;
    DTRT_RETURN_IF_ERROR(preprocess_plan(layout, geom, Normalization(), kernels, mem.data(), mem.size(), &plan));
    ImageRef ref;
    ref.plane[0] = f.rgb, ref.bytes[0] = size_t{f.width} * f.height * 3;
    DTRT_RETURN_IF_ERROR(preprocess_image(plan, ref, staging_.data() + i * plane));
    // As drivetok's camera chain: the rig's K is for its image size; this image is that resized.
    double k_image[9];
    scale_intrinsics(cam.K, cam.width, cam.height, f.width, f.height, k_image);
    resize_crop_intrinsics(geom, k_image, cam.K);
    cam.width = c.img_w, cam.height = c.img_h;
  }
  DTRT_RETURN_IF_ERROR(validate_rig(model_rig));
  DTRT_RETURN_IF_ERROR(pipe_.use(model_.file, model_rig, popts_));
  return run_pipeline(staging_.data(), tokens);
}

}  // namespace dtrt
