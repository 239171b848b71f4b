#include "host/jpeg.h"

#include <cstdio>
#include <string>

#ifdef DT_HAVE_TURBOJPEG
#include <turbojpeg.h>
#endif

namespace dtrt {

namespace {
constexpr uint32_t kMaxSide = 16384;  // a bigger "camera image" is a hostile header, not a camera

std::string first_bytes(const uint8_t* b, size_t n) {
  std::string s;
  char hex[4];
  for (size_t i = 0; i < n && i < 4; ++i) {
    std::snprintf(hex, sizeof hex, "%02x", b[i]);
    s += (i ? " " : "") + std::string(hex);
  }
  return s.empty() ? "nothing: empty file" : s;
}

#ifdef DT_HAVE_TURBOJPEG
// The handle freed on every path (TurboJPEG handles are C objects).
struct TjHandle {
  tjhandle h;
  explicit TjHandle(tjhandle x) : h(x) {}
  ~TjHandle() {
    if (h) tjDestroy(h);
  }
  TjHandle(const TjHandle&) = delete;
  TjHandle& operator=(const TjHandle&) = delete;
};
#endif
}  // namespace

bool looks_like_jpeg(const uint8_t* bytes, size_t size) {
  return size >= 3 && bytes[0] == 0xFF && bytes[1] == 0xD8 && bytes[2] == 0xFF;
}

#ifdef DT_HAVE_TURBOJPEG
Status decode_jpeg_rgb(const uint8_t* bytes, size_t size, const std::string& what, RgbImage* out) {
  if (!looks_like_jpeg(bytes, size))
    return make_status(StatusCode::kInvalidArgument, "%s: not a JPEG (starts with %s, a JPEG with ff d8 ff)",
                       what.c_str(), first_bytes(bytes, size).c_str());
  TjHandle tj(tjInitDecompress());
  if (!tj.h) return make_status(StatusCode::kInternal, "%s: cannot start the JPEG decoder", what.c_str());
  int w = 0, h = 0, subsamp = 0, colorspace = 0;
  if (tjDecompressHeader3(tj.h, bytes, static_cast<unsigned long>(size), &w, &h, &subsamp, &colorspace) != 0)
    return make_status(StatusCode::kInvalidArgument, "%s: corrupt JPEG: %s", what.c_str(), tjGetErrorStr2(tj.h));
  if (w <= 0 || h <= 0 || static_cast<uint32_t>(w) > kMaxSide || static_cast<uint32_t>(h) > kMaxSide)
    return make_status(StatusCode::kInvalidArgument, "%s: JPEG of %dx%d pixels, at most %u a side", what.c_str(), w, h,
                       kMaxSide);
  RgbImage img;
  img.width = static_cast<uint32_t>(w), img.height = static_cast<uint32_t>(h);
  img.rgb.resize(static_cast<size_t>(w) * h * 3);
  // A truncated file decodes with a warning (grey rows at the bottom): refused, since those
  // rows would be tokenised as if the camera had seen them.
  if (tjDecompress2(tj.h, bytes, static_cast<unsigned long>(size), img.rgb.data(), w, w * 3, h, TJPF_RGB,
                    TJFLAG_ACCURATEDCT) != 0)
    return make_status(StatusCode::kInvalidArgument, "%s: corrupt JPEG: %s", what.c_str(), tjGetErrorStr2(tj.h));
  *out = std::move(img);
  return Status::Ok();
}

Status encode_jpeg_rgb(const uint8_t* rgb, uint32_t width, uint32_t height, int quality, std::vector<uint8_t>* out) {
  if (!rgb || !width || !height || width > kMaxSide || height > kMaxSide || quality < 1 || quality > 100)
    return make_status(StatusCode::kInvalidArgument, "encode_jpeg_rgb: bad image %ux%u or quality %d", width, height,
                       quality);
  TjHandle tj(tjInitCompress());
  if (!tj.h) return make_status(StatusCode::kInternal, "cannot start the JPEG encoder");
  unsigned char* buf = nullptr;
  unsigned long n = 0;
  if (tjCompress2(tj.h, rgb, static_cast<int>(width), static_cast<int>(width * 3), static_cast<int>(height), TJPF_RGB,
                  &buf, &n, TJSAMP_420, quality, TJFLAG_ACCURATEDCT) != 0) {
    tjFree(buf);
    return make_status(StatusCode::kInternal, "JPEG encoding failed: %s", tjGetErrorStr2(tj.h));
  }
  out->assign(buf, buf + n);
  tjFree(buf);
  return Status::Ok();
}
#else
Status decode_jpeg_rgb(const uint8_t* bytes, size_t size, const std::string& what, RgbImage*) {
  if (!looks_like_jpeg(bytes, size))
    return make_status(StatusCode::kInvalidArgument, "%s: not a JPEG (starts with %s)", what.c_str(),
                       first_bytes(bytes, size).c_str());
  return make_status(StatusCode::kUnsupported, "%s: this build has no JPEG decoder (built without libturbojpeg)",
                     what.c_str());
}
Status encode_jpeg_rgb(const uint8_t*, uint32_t, uint32_t, int, std::vector<uint8_t>*) {
  return make_status(StatusCode::kUnsupported, "this build has no JPEG encoder (built without libturbojpeg)");
}
#endif

}  // namespace dtrt
