// JPEG decoding and encoding through libjpeg-turbo's TurboJPEG API (Debian's
// libturbojpeg0-dev): what the nuScenes-layout reader decodes (host/nuscenes_dataset.h)
// and what the fixture writer (dt-make-nuscenes) encodes. 8-bit RGB only, bytes R G B,
// rows packed (stride = 3·width), which is the RGB24 layout the camera preprocessing
// (runtime/kernels/ref/preprocess.h) reads. Host code: allocates.
//
// A build without the library (the aarch64 cross build has no arm64 libturbojpeg) still
// links: every call returns kUnsupported "built without libturbojpeg".
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "runtime/core/status.h"

namespace dtrt {

struct RgbImage {
  uint32_t width = 0, height = 0;
  std::vector<uint8_t> rgb;  // [height][width][3]
};

// True when the bytes start as a JPEG does (SOI marker FF D8 then a marker FF): checked
// before decoding, so that a PNG or a text file renamed .jpg gets "not a JPEG".
bool looks_like_jpeg(const uint8_t* bytes, size_t size);

// Decodes a whole JPEG (any chroma subsampling, greyscale included) to RGB. Errors name
// `what` (the file): kInvalidArgument "WHAT: not a JPEG (starts with ...)" or
// "WHAT: corrupt JPEG: <libjpeg-turbo's reason>". Images above 16384 pixels a side are
// refused before the pixel buffer is made.
Status decode_jpeg_rgb(const uint8_t* bytes, size_t size, const std::string& what, RgbImage* out);

// Encodes RGB (stride 3·width) as a baseline JPEG, 4:2:0, quality 1..100.
Status encode_jpeg_rgb(const uint8_t* rgb, uint32_t width, uint32_t height, int quality, std::vector<uint8_t>* out);

}  // namespace dtrt
