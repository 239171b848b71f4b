// One camera of the frame loop, from its stream to its slice of the model input: the
// source, the resize/crop and preprocessing plans that make the model input from the
// source's frames, the intrinsics moved with them, and an optional recorder.
//
//   CameraChain c;
//   c.set_up(spec, ctx, "auto", &model_rig.cams[i]);   // makes and opens the source
//   c.record_to("DIR/CAM_FRONT.dtraw");               // optional
//   c.source()->start();  … per frame set: c.take(frame, input + i·3·H·W, &err) …
//
// Everything is allocated in set_up; take() allocates nothing.
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include "firmware/camera_source.h"
#include "firmware/camera_spec.h"
#include "firmware/frame_recorder.h"
#include "runtime/kernels/ref/preprocess.h"

namespace dtrt {

class CameraChain {
 public:
  // Makes the source for `spec` (its registry row), opens it, plans the resize/crop and
  // the preprocessing from the stream it negotiated to the model input, and writes the
  // rig camera as the model sees it into *model_cam: ctx.cam with K moved from the rig
  // image to the stream (scale_intrinsics) and through the resize/crop, at the model size.
  // kernels: the set whose preprocessing runs, as preprocess_plan takes it (null: the active set).
  Status set_up(const CameraSpec& spec, const CameraContext& ctx, const char* kernels, RigCamera* model_cam);
  Status record_to(const char* path);  // every frame take() accepts, to a .dtraw file

  // A frame of this camera → dst [3][H][W] of the model input (and the recording). False
  // when it could not be preprocessed (counted; the camera is missing from the set). A
  // failed recording write stops the recording and is returned in *record_error.
  bool take(const CameraFrame& frame, float* dst, Status* record_error);

  CameraSource* source() const { return src_.get(); }
  // For DrivetokHooks::wrap_source (fault injection in tests): the wrapper must keep the
  // layout the plans were made for.
  std::unique_ptr<CameraSource>* source_slot() { return &src_; }
  const ResizeCrop& geometry() const { return geom_; }
  const char* kernel() const;  // the name of the kernel set whose preprocessing runs
  bool recording() const { return recorder_.is_open(); }
  uint64_t preprocess_errors() const { return preprocess_errors_; }
  // The stream's aspect ratio differs from the rig image's (K is then rescaled per axis).
  bool aspect_differs(const RigCamera& rig_cam) const;
  void stop();

 private:
  std::unique_ptr<CameraSource> src_;
  ResizeCrop geom_{};
  std::vector<uint8_t> plan_mem_;
  PreprocessPlan plan_{};
  FrameRecorder recorder_;
  uint64_t preprocess_errors_ = 0;
};

}  // namespace dtrt
