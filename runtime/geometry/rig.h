// The camera rig as the runtime sees it: plain data, parsed elsewhere (the rig file
// parser lives in firmware/, since the runtime opens no files and parses no text).
#pragma once
#include <cstdint>

#include "runtime/core/config.h"

namespace dtrt {

struct RigCamera {
  char name[32];
  uint32_t width, height;  // image size the intrinsics refer to, pixels
  double K[9];             // row-major 3×3 pinhole intrinsics, pixels
  double translation[3];   // cam→ego, metres (ego: x forward, y left, z up)
  double rotation[4];      // cam→ego unit quaternion (w, x, y, z); camera axes OpenCV
  char source[64];         // stream source spec ("synthetic", "v4l2:/dev/video0", ...)
};

struct Rig {
  char name[32];
  uint32_t n_cams;
  RigCamera cams[kMaxCams];
};

// Structural checks: camera count, positive sizes, finite numbers, K's last row,
// non-zero quaternion. The message names the camera and the field.
Status validate_rig(const Rig& rig);

}  // namespace dtrt
