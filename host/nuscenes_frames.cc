// The image side of the nuScenes-layout reader (host/nuscenes_dataset.h): a sample's JPEGs
// decoded, resized and cropped into the model input exactly as drivetok does a camera
// stream (plan_resize_crop, preprocess_image), and each K moved by the same geometry
// (resize_crop_intrinsics), so the tokenizer's rig matches the pixels it is given.
#include <cstring>
#include <string>
#include <vector>

#include "host/jpeg.h"
#include "host/nuscenes_dataset.h"
#include "host/regular_file.h"
#include "runtime/kernels/ref/preprocess.h"

namespace dtrt {

namespace {

constexpr uint64_t kMaxImageBytes = 64u << 20;  // a 1600×900 nuScenes JPEG is ~0.2 MB

void copy_name(char* dst, size_t n, const std::string& s) {
  std::memset(dst, 0, n);
  std::memcpy(dst, s.data(), std::min(s.size(), n - 1));
}

// One camera: decode, check the size, preprocess into `plane` [3][H][W], K at the model input.
Status load_camera(const std::string& root, const NuScenesCamera& cam, uint32_t w, uint32_t h, const char* kernels,
                   float* plane, RigCamera* out) {
  const std::string path = root + "/" + cam.filename;
  std::vector<uint8_t> bytes;
  DTRT_RETURN_IF_ERROR(read_regular_file(path, &bytes, kMaxImageBytes, "camera image"));
  RgbImage img;
  DTRT_RETURN_IF_ERROR(decode_jpeg_rgb(bytes.data(), bytes.size(), path, &img));
  // camera_intrinsic refers to sample_data's size: another size would make K wrong.
  if (img.width != cam.width || img.height != cam.height)
    return make_status(StatusCode::kInvalidArgument, "%s: image is %ux%u, sample_data %s says %ux%u", path.c_str(),
                       img.width, img.height, cam.sample_data_token.c_str(), cam.width, cam.height);
  ImageLayout layout;
  layout.format = PixelFormat::kRGB24;
  layout.width = img.width, layout.height = img.height, layout.stride[0] = img.width * 3;
  ResizeCrop geom;
  DTRT_RETURN_IF_ERROR(plan_resize_crop(img.width, img.height, w, h, &geom));
  std::vector<uint8_t> mem(preprocess_plan_bytes(w, h));
  PreprocessPlan plan;
  DTRT_RETURN_IF_ERROR(preprocess_plan(layout, geom, Normalization(), kernels, mem.data(), mem.size(), &plan));
  ImageRef ref;
  ref.plane[0] = img.rgb.data(), ref.bytes[0] = img.rgb.size();
  DTRT_RETURN_IF_ERROR(preprocess_image(plan, ref, plane));
  copy_name(out->name, sizeof out->name, cam.channel);
  copy_name(out->source, sizeof out->source, "nuscenes");
  out->width = w, out->height = h;
  resize_crop_intrinsics(geom, cam.K, out->K);
  std::memcpy(out->translation, cam.translation, sizeof out->translation);
  std::memcpy(out->rotation, cam.rotation, sizeof out->rotation);
  return Status::Ok();
}

}  // namespace

Status load_nuscenes_frames(const NuScenesIndex& index, const NuScenesSample& sample, uint32_t model_w,
                            uint32_t model_h, const char* kernels, float* input, Rig* rig) {
  if (!input || !rig || sample.cams.empty() || sample.cams.size() > kMaxCams)
    return make_status(StatusCode::kInvalidArgument, "load_nuscenes_frames: bad arguments");
  try {
    Rig r;
    std::memset(&r, 0, sizeof r);
    copy_name(r.name, sizeof r.name, "nuscenes");
    r.n_cams = static_cast<uint32_t>(sample.cams.size());
    const size_t plane = size_t{3} * model_w * model_h;
    for (size_t c = 0; c < sample.cams.size(); ++c)
      DTRT_RETURN_IF_ERROR(load_camera(index.root, sample.cams[c], model_w, model_h, kernels, input + c * plane, &r.cams[c]));
    Status st = validate_rig(r);
    if (!st.ok()) return make_status(st.code, "sample %s: %s", sample.token.c_str(), st.message);
    *rig = r;
    return Status::Ok();
  } catch (const std::exception& e) {
    return make_status(StatusCode::kIoError, "sample %s: %s", sample.token.c_str(), e.what());
  }
}

}  // namespace dtrt
