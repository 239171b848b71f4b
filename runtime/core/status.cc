#include "runtime/core/status.h"

#include <cstdio>

namespace dtrt {

const char* status_code_name(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return "ok";
    case StatusCode::kInvalidArgument: return "invalid argument";
    case StatusCode::kBadModelFile: return "bad model file";
    case StatusCode::kShapeMismatch: return "shape mismatch";
    case StatusCode::kMissingTensor: return "missing tensor";
    case StatusCode::kBadRig: return "bad rig";
    case StatusCode::kArenaTooSmall: return "arena too small";
    case StatusCode::kUnsupported: return "unsupported";
    case StatusCode::kIoError: return "i/o error";
    case StatusCode::kInternal: return "internal error";
  }
  return "unknown";
}

Status make_status(StatusCode code, const char* fmt, ...) {
  Status st;
  st.code = code;
  int n = std::snprintf(st.message, sizeof st.message, "%s: ", status_code_name(code));
  if (n < 0) n = 0;
  va_list ap;
  va_start(ap, fmt);
  std::vsnprintf(st.message + n, sizeof st.message - static_cast<unsigned>(n), fmt, ap);
  va_end(ap);
  return st;
}

}  // namespace dtrt
