#include "firmware/camera_source.h"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>

namespace dtrt {

uint64_t monotonic_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<uint64_t>(ts.tv_sec) * 1000000000ull + static_cast<uint64_t>(ts.tv_nsec);
}

bool parse_pixel_format(const char* name, PixelFormat* out) {
  static const struct {
    const char* name;
    PixelFormat f;
  } kNames[] = {{"YUYV", PixelFormat::kYUYV}, {"UYVY", PixelFormat::kUYVY}, {"NV12", PixelFormat::kNV12},
                {"RGB24", PixelFormat::kRGB24}, {"BGR24", PixelFormat::kBGR24}};
  for (const auto& n : kNames)
    if (std::strcmp(name, n.name) == 0) {
      *out = n.f;
      return true;
    }
  return false;
}

uint32_t default_stride(PixelFormat f, uint32_t width, int plane) {
  switch (f) {
    case PixelFormat::kYUYV:
    case PixelFormat::kUYVY: return plane == 0 ? 2 * width : 0;
    case PixelFormat::kNV12: return plane <= 1 ? width : 0;
    case PixelFormat::kRGB24:
    case PixelFormat::kBGR24: return plane == 0 ? 3 * width : 0;
  }
  return 0;
}

namespace {

bool parse_u64(const char* s, uint64_t* out) {
  if (!*s || *s == '-' || *s == '+') return false;
  errno = 0;
  char* end = nullptr;
  const unsigned long long v = std::strtoull(s, &end, 10);
  if (errno != 0 || *end != '\0') return false;
  *out = v;
  return true;
}

bool parse_u32(const char* s, uint32_t lo, uint32_t hi, uint32_t* out) {
  uint64_t v;
  if (!parse_u64(s, &v) || v < lo || v > hi) return false;
  *out = static_cast<uint32_t>(v);
  return true;
}

Status spec_error(const char* text, const char* why) {
  return make_status(StatusCode::kInvalidArgument, "source \"%s\": %s (forms: v4l2:/dev/videoN, libcamera:ID, synthetic, "
                     "replay:PATH, each with ,key=value options)", text, why);
}

}  // namespace

Status parse_camera_spec(const char* text, CameraSpec* out) {
  if (!text || !out) return make_status(StatusCode::kInvalidArgument, "parse_camera_spec: null argument");
  CameraSpec s;
  const size_t len = std::strlen(text);
  if (len == 0) return spec_error(text, "empty");
  if (len >= sizeof s.text) return spec_error(text, "too long");
  std::memcpy(s.text, text, len + 1);

  char buf[sizeof s.text];
  std::memcpy(buf, text, len + 1);
  char* opts = std::strchr(buf, ',');
  if (opts) *opts++ = '\0';
  char* arg = std::strchr(buf, ':');
  if (arg) *arg++ = '\0';
  if (std::strcmp(buf, "v4l2") == 0) s.kind = CameraSpec::kV4l2;
  else if (std::strcmp(buf, "libcamera") == 0) s.kind = CameraSpec::kLibcamera;
  else if (std::strcmp(buf, "synthetic") == 0) s.kind = CameraSpec::kSynthetic;
  else if (std::strcmp(buf, "replay") == 0) s.kind = CameraSpec::kReplay;
  else return spec_error(text, "unknown kind");
  if (s.kind == CameraSpec::kSynthetic) {
    if (arg) return spec_error(text, "synthetic takes no ':' argument");
  } else {
    if (!arg || !*arg) return spec_error(text, "missing the device, camera id or path after ':'");
    if (std::strlen(arg) >= sizeof s.arg) return spec_error(text, "argument too long");
    std::memcpy(s.arg, arg, std::strlen(arg) + 1);
  }
  while (opts && *opts) {
    char* next = std::strchr(opts, ',');
    if (next) *next++ = '\0';
    char* eq = std::strchr(opts, '=');
    if (!eq || eq == opts || !eq[1]) return spec_error(text, "options are key=value");
    *eq = '\0';
    const char* key = opts;
    const char* val = eq + 1;
    char why[96];
    if (std::strcmp(key, "fmt") == 0) {
      if (!parse_pixel_format(val, &s.format)) {
        std::snprintf(why, sizeof why, "fmt=%s is not one of YUYV, UYVY, NV12, RGB24, BGR24", val);
        return spec_error(text, why);
      }
      s.have_format = true;
    } else if (std::strcmp(key, "size") == 0) {
      unsigned w = 0, h = 0;
      char tail = 0;
      if (std::sscanf(val, "%ux%u%c", &w, &h, &tail) != 2 || w < 4 || h < 2 || w > 16384 || h > 16384)
        return spec_error(text, "size must be WxH within 4x2..16384x16384");
      s.width = w, s.height = h;
    } else if (std::strcmp(key, "fps") == 0) {
      if (!parse_u32(val, 1, 1000, &s.fps)) return spec_error(text, "fps must be 1..1000");
    } else if (std::strcmp(key, "buffers") == 0) {
      if (!parse_u32(val, 2, 32, &s.buffers)) return spec_error(text, "buffers must be 2..32");
    } else if (std::strcmp(key, "loop") == 0) {
      uint32_t v;
      if (!parse_u32(val, 0, 1, &v)) return spec_error(text, "loop must be 0 or 1");
      s.loop = v != 0;
    } else if (std::strcmp(key, "stall_after") == 0) {
      if (!parse_u64(val, &s.stall_after)) return spec_error(text, "stall_after must be a frame count");
      s.have_stall = true;
    } else if (std::strcmp(key, "seed") == 0) {
      if (!parse_u64(val, &s.seed)) return spec_error(text, "seed must be a number");
      s.have_seed = true;
    } else {
      std::snprintf(why, sizeof why, "unknown option '%s'", key);
      return spec_error(text, why);
    }
    opts = next;
  }
  const bool pacing_keys_ok = s.kind == CameraSpec::kSynthetic || s.kind == CameraSpec::kReplay;
  if ((s.have_stall && !pacing_keys_ok) || (s.loop && s.kind != CameraSpec::kReplay) ||
      (s.have_seed && s.kind != CameraSpec::kSynthetic) || (s.buffers && s.kind == CameraSpec::kSynthetic))
    return spec_error(text, "option not supported by this kind of source");
  *out = s;
  return Status::Ok();
}

}  // namespace dtrt
