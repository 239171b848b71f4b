// libFuzzer target: the camera source spec parser (firmware/camera_spec.h), the text of
// drivetok's --cam and a rig's "source" field. Whatever it accepts must name a kind and
// respect every option's range.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

#include "firmware/camera_spec.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);  // NULs cut it, as argv would
  dtrt::CameraSpec s;
  if (!dtrt::parse_camera_spec(text.c_str(), &s).ok()) return 0;
  if (!s.kind || std::strlen(s.text) != std::strlen(text.c_str())) std::abort();
  if ((s.width || s.height) && (s.width < 4 || s.height < 2 || s.width > 16384 || s.height > 16384)) std::abort();
  if (s.fps > 1000 || (s.buffers && (s.buffers < 2 || s.buffers > 32))) std::abort();
  return 0;
}
