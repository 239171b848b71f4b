// validate_rig: runtime code, so no allocation, no exceptions, no std::string.
#include "runtime/geometry/rig.h"

#include <cmath>

namespace dtrt {

namespace {

// Length of a NUL-terminated string stored in a fixed char array, or -1 if there is no NUL.
template <int N>
int bounded_len(const char (&s)[N]) {
  for (int i = 0; i < N; ++i)
    if (s[i] == '\0') return i;
  return -1;
}

bool all_finite(const double* v, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

}  // namespace

Status validate_rig(const Rig& rig) {
  if (bounded_len(rig.name) < 0) return make_status(StatusCode::kBadRig, "rig name is not NUL-terminated");
  if (rig.n_cams == 0) return make_status(StatusCode::kBadRig, "rig has no cameras");
  if (rig.n_cams > kMaxCams)
    return make_status(StatusCode::kBadRig, "%u cameras, at most %u", rig.n_cams, kMaxCams);
  for (uint32_t c = 0; c < rig.n_cams; ++c) {
    const RigCamera& cam = rig.cams[c];
    const int nlen = bounded_len(cam.name);
    if (nlen < 0) return make_status(StatusCode::kBadRig, "camera %u: name is not NUL-terminated", c);
    // "camera 2 (CAM_BACK)" in every message below.
#define CAM_ERR(fmt, ...) \
  make_status(StatusCode::kBadRig, "camera %u (%.*s): " fmt, c, nlen, cam.name, ##__VA_ARGS__)
    if (bounded_len(cam.source) < 0) return CAM_ERR("source is not NUL-terminated");
    if (cam.width == 0 || cam.height == 0)
      return CAM_ERR("image size %ux%u must be positive", cam.width, cam.height);
    if (!all_finite(cam.K, 9)) return CAM_ERR("K has a non-finite number");
    if (cam.K[6] != 0.0 || cam.K[7] != 0.0 || cam.K[8] != 1.0)
      return CAM_ERR("K must have last row [0, 0, 1]");
    if (cam.K[3] != 0.0) return CAM_ERR("K must be upper triangular (K[1][0] = 0)");
    if (!(cam.K[0] > 0.0) || !(cam.K[4] > 0.0)) return CAM_ERR("K: fx and fy must be positive");
    if (!all_finite(cam.translation, 3)) return CAM_ERR("translation has a non-finite number");
    if (!all_finite(cam.rotation, 4)) return CAM_ERR("rotation has a non-finite number");
    const double n2 = cam.rotation[0] * cam.rotation[0] + cam.rotation[1] * cam.rotation[1] +
                      cam.rotation[2] * cam.rotation[2] + cam.rotation[3] * cam.rotation[3];
    if (!(n2 > 1e-12)) return CAM_ERR("rotation quaternion is zero");
    if (!std::isfinite(n2)) return CAM_ERR("rotation quaternion is too large");
#undef CAM_ERR
  }
  return Status::Ok();
}

}  // namespace dtrt
