// Status codes with messages. The runtime never throws and never exits: every
// fallible call returns a Status, and tools print status.message and exit non-zero.
#pragma once
#include <cstdarg>

namespace dtrt {

enum class StatusCode : int {
  kOk = 0,
  kInvalidArgument,  // a caller passed something malformed (null, wrong shape, bad option)
  kBadModelFile,     // the .dtm bytes fail validation (magic, version, bounds, checksum)
  kShapeMismatch,    // a tensor's shape does not match the model config
  kMissingTensor,    // a tensor the config needs is not in the file
  kBadRig,           // camera rig malformed or inconsistent with the model
  kArenaTooSmall,    // the caller's arena is smaller than required_arena_bytes
  kUnsupported,      // valid but not implemented (dtype, preset feature)
  kIoError,          // host tools only: a file could not be read or written
  kInternal,         // a bug: an invariant the runtime relies on did not hold
};

const char* status_code_name(StatusCode code);

// Fixed-size so that returning one never allocates.
struct Status {
  StatusCode code = StatusCode::kOk;
  char message[224] = {0};

  bool ok() const { return code == StatusCode::kOk; }
  static Status Ok() { return Status(); }
};

// printf-style constructor; the message is truncated to fit.
Status make_status(StatusCode code, const char* fmt, ...) __attribute__((format(printf, 2, 3)));

#define DTRT_RETURN_IF_ERROR(expr)        \
  do {                                    \
    ::dtrt::Status _st = (expr);          \
    if (!_st.ok()) return _st;            \
  } while (0)

}  // namespace dtrt
