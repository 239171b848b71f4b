// Reading a whole input file that must be a regular file: the size comes from fstat of the
// opened descriptor (never from seeking, which a directory or a pipe answers with garbage:
// dt-inspect on a directory used to abort on a "size" of 2^63), anything that is not a
// regular file (a directory, FIFO, device, socket) is refused before a byte is read (a FIFO
// is opened non-blocking, so refusing it cannot hang), and a file that shrinks or grows
// while it is read is an error rather than half a file. Host code.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "runtime/core/status.h"

namespace dtrt {

// kIoError "cannot read [WHAT ]'PATH': REASON" (errno's text, "not a regular file (a
// directory)", "larger than N bytes", "changed while it was read"); `what` ("rig file")
// says what the file was meant to be. `max_bytes` bounds what is read.
Status read_regular_file(const std::string& path, std::vector<uint8_t>* out, uint64_t max_bytes = UINT64_MAX,
                         const char* what = nullptr);
Status read_regular_file(const std::string& path, std::string* out, uint64_t max_bytes = UINT64_MAX,
                         const char* what = nullptr);

// The same into storage the caller sizes: `reserve(size)` returns where `size` bytes go
// (AlignedBytes of host/model_writer.h), or null when it cannot (then kIoError).
template <class Reserve>
Status read_regular_file_into(const std::string& path, uint64_t max_bytes, const char* what, Reserve reserve);

// The parts the template is built from.
class RegularFile {
 public:
  ~RegularFile();
  Status open(const std::string& path, uint64_t max_bytes, const char* what);  // then size() is fstat's
  uint64_t size() const { return size_; }
  Status read_all(void* dst);  // exactly size() bytes, and then end of file
 private:
  Status error(const char* why) const;
  std::string path_, what_;
  int fd_ = -1;
  uint64_t size_ = 0;
};

template <class Reserve>
Status read_regular_file_into(const std::string& path, uint64_t max_bytes, const char* what, Reserve reserve) {
  RegularFile f;
  DTRT_RETURN_IF_ERROR(f.open(path, max_bytes, what));
  void* dst = reserve(static_cast<size_t>(f.size()));
  if (!dst && f.size() > 0)
    return make_status(StatusCode::kIoError, "cannot read '%s': no memory for %llu bytes", path.c_str(),
                       static_cast<unsigned long long>(f.size()));
  return f.read_all(dst);
}

}  // namespace dtrt
