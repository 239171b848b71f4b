// Tokenising frame sets handed in by a caller (the Python package's Tokenizer,
// python/drivetok): one model, one rig, one Pipeline and arena, either
//   - the model's own input: [n_cams][3][H][W] f32, normalised as the tokenizer expects
//     (read in place: one copy into the arena's planned input buffer), or
//   - RGB24 images, one per rig camera at any size: resized and cropped into the model input
//     as drivetok does a camera stream (plan_resize_crop, preprocess_image), each K scaled
//     from the rig's image size to the image's and then moved by the same resize and crop,
//     so the same pixels and calibration give drivetok's tokens bit for bit.
// The Pipeline is initialised again (same arena) only when the rig at the model input changes.
// Host code: allocates.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "host/host_runtime.h"
#include "host/rig_pipeline.h"
#include "host/thread_pool.h"
#include "host/token_header.h"

namespace dtrt {

struct RgbFrame {
  const uint8_t* rgb = nullptr;  // rows packed, 3 bytes per pixel
  uint32_t width = 0, height = 0;
};

class FrameTokenizer {
 public:
  Status open(const std::string& model_path, const Rig& rig, int threads, const std::string& kernels);
  const ModelConfig& config() const { return model_.file.config; }
  const uint8_t* model_sha256() const { return model_hash_; }
  ModelPrecision precision() const { return precision_; }
  const uint8_t* rig_sha256() const { return pipe_.rig_sha256(); }  // of the rig the last run used
  size_t token_floats() const { return size_t{32} * 32 * model_.file.config.c_tok; }

  Status run(const float* input, float* tokens);                                   // the model's layout
  Status run_rgb(const RgbFrame* frames, size_t n_frames, float* tokens);  // one per rig camera

 private:
  Status run_pipeline(const float* input, float* tokens);

  HostModel model_;
  Rig rig_;  // as given
  std::string kernels_;
  std::unique_ptr<ThreadPool> pool_;
  PipelineOptions popts_;
  RigPipeline pipe_;
  std::vector<float> staging_;  // the preprocessed RGB frames before the Pipeline is (re)initialised
  uint8_t model_hash_[32] = {};
  ModelPrecision precision_ = ModelPrecision::kF32;
};

}  // namespace dtrt
