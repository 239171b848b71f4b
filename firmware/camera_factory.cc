// make_camera_source: the one place that knows every kind of source (and so the one
// object that pulls in libcamera when it is built with it).
#include <cstdio>
#include <new>

#include "firmware/camera_source.h"
#include "firmware/libcamera_source.h"
#include "firmware/replay_source.h"
#include "firmware/synthetic_source.h"
#include "firmware/v4l2_source.h"

namespace dtrt {

Status make_camera_source(const CameraSpec& spec, const RigCamera& cam, uint32_t model_w, uint32_t model_h,
                          std::unique_ptr<CameraSource>* out, V4l2Syscalls* v4l2) {
  CameraSource* src = nullptr;
  switch (spec.kind) {
    case CameraSpec::kV4l2: {
      V4l2Options o;
      std::snprintf(o.path, sizeof o.path, "%s", spec.arg);
      o.have_format = spec.have_format;
      o.format = spec.format;
      // The size the rig's K refers to, unless the spec names one: the driver may adjust it.
      o.width = spec.width ? spec.width : cam.width;
      o.height = spec.height ? spec.height : cam.height;
      o.fps = spec.fps;
      o.buffers = spec.buffers ? spec.buffers : 4;
      src = new (std::nothrow) V4l2Source(o, v4l2 ? v4l2 : real_v4l2_syscalls());
      break;
    }
    case CameraSpec::kLibcamera: return make_libcamera_source(spec, cam, out);
    case CameraSpec::kSynthetic: {
      SyntheticOptions o;
      o.cam = cam;
      if (spec.width) {
        o.width = spec.width, o.height = spec.height;
      } else {  // the rig camera's image scaled to just cover the model input (no anisotropic K)
        const double sx = static_cast<double>(model_w) / cam.width, sy = static_cast<double>(model_h) / cam.height;
        const double sc = sx > sy ? sx : sy;
        o.width = static_cast<uint32_t>(cam.width * sc + 0.5), o.height = static_cast<uint32_t>(cam.height * sc + 0.5);
        if (o.width < model_w) o.width = model_w;
        if (o.height < model_h) o.height = model_h;
        o.width += o.width & 1u, o.height += o.height & 1u;  // even, for the YUV formats
      }
      o.have_format = spec.have_format;
      o.format = spec.format;
      o.fps = spec.fps;
      o.stall_after = spec.have_stall ? spec.stall_after : UINT64_MAX;
      o.seed = spec.seed;
      o.have_seed = spec.have_seed;
      src = new (std::nothrow) SyntheticSource(o);
      break;
    }
    case CameraSpec::kReplay: {
      ReplayOptions o;
      std::snprintf(o.path, sizeof o.path, "%s", spec.arg);
      o.fps = spec.fps;
      o.loop = spec.loop;
      o.stall_after = spec.have_stall ? spec.stall_after : UINT64_MAX;
      src = new (std::nothrow) ReplaySource(o);
      break;
    }
  }
  if (!src) return make_status(StatusCode::kInternal, "out of memory creating camera source %s", spec.text);
  out->reset(src);
  return Status::Ok();
}

}  // namespace dtrt
