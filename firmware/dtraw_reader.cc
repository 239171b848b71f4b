#include "firmware/dtraw_reader.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace dtrt {

namespace {

// pread of all n bytes at off, retrying EINTR and partial reads; the bytes it got.
size_t pread_all(int fd, uint8_t* dst, size_t n, uint64_t off) {
  size_t got = 0;
  while (got < n) {
    const ssize_t r = ::pread(fd, dst + got, n - got, static_cast<off_t>(off + got));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    got += static_cast<size_t>(r);
  }
  return got;
}

Status file_length(int fd, const char* name, uint64_t* out) {
  struct stat st;
  if (fstat(fd, &st) != 0) return make_status(StatusCode::kIoError, "replay %s: fstat: %s", name, std::strerror(errno));
  if (!S_ISREG(st.st_mode)) return make_status(StatusCode::kInvalidArgument, "replay %s: not a regular file", name);
  *out = static_cast<uint64_t>(st.st_size);
  return Status::Ok();
}

// A Status's message without its "<code name>: " prefix, to wrap it in another.
const char* without_code(const Status& s) {
  const size_t n = std::strlen(status_code_name(s.code));
  return std::strncmp(s.message, status_code_name(s.code), n) == 0 && s.message[n] == ':' ? s.message + n + 2 : s.message;
}

uint64_t get64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

}  // namespace

Status plan_dtraw(const uint8_t* header, size_t header_size, uint64_t file_bytes, DtrawPlan* out) {
  if (file_bytes < 64)
    return make_status(StatusCode::kInvalidArgument, "raw dump: %llu bytes, shorter than the 64-byte header",
                       static_cast<unsigned long long>(file_bytes));
  DtrawPlan p;
  DTRT_RETURN_IF_ERROR(parse_dtraw_header(header, header_size, &p.layout, &p.header));
  p.file_bytes = file_bytes;
  p.frames = (file_bytes - 64) / p.header.record_bytes;  // record_bytes >= 128: checked by the header
  p.tail_bytes = (file_bytes - 64) % p.header.record_bytes;
  if (p.frames == 0)
    return make_status(StatusCode::kInvalidArgument, "raw dump: %llu bytes after the header, not one whole %u-byte frame record",
                       static_cast<unsigned long long>(file_bytes - 64), p.header.record_bytes);
  *out = p;
  return Status::Ok();
}

Status DtrawReader::open(const char* path) {
  close();
  const int fd = ::open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return make_status(StatusCode::kIoError, "replay %s: cannot open: %s", path, std::strerror(errno));
  return open_fd(fd, path);
}

Status DtrawReader::open_fd(int fd, const char* name) {
  close();
  fd_ = fd;
  std::snprintf(name_, sizeof name_, "%s", name);
  uint64_t len = 0;
  Status s = file_length(fd_, name_, &len);
  if (s.ok()) {
    uint8_t h[64] = {0};
    const size_t got = pread_all(fd_, h, sizeof h, 0);
    s = plan_dtraw(h, got, got < sizeof h ? got : len, &plan_);
    if (!s.ok()) s = make_status(s.code, "replay %s: %s", name_, without_code(s));
  }
  if (!s.ok()) close();
  return s;
}

void DtrawReader::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  plan_ = DtrawPlan();
}

Status DtrawReader::read_frame(uint64_t k, uint8_t* dst, size_t dst_bytes, uint64_t* timestamp_ns, uint64_t* sequence) {
  if (fd_ < 0) return make_status(StatusCode::kInvalidArgument, "replay: reader not open");
  const DtrawHeader& h = plan_.header;
  if (k >= plan_.frames || dst_bytes < h.frame_bytes)
    return make_status(StatusCode::kInvalidArgument, "replay %s: frame %llu of %llu, or a %zu-byte buffer for %u bytes", name_,
                       static_cast<unsigned long long>(k), static_cast<unsigned long long>(plan_.frames), dst_bytes,
                       h.frame_bytes);
  const uint64_t at = 64 + k * h.record_bytes;  // k < frames <= file length / record_bytes: no overflow
  uint8_t rec[16];
  const bool whole = pread_all(fd_, rec, sizeof rec, at) == sizeof rec && pread_all(fd_, dst, h.frame_bytes, at + 64) == h.frame_bytes;
  if (!whole) {
    uint64_t len = 0;
    (void)file_length(fd_, name_, &len);
    return make_status(StatusCode::kIoError, "replay %s: frame %llu cannot be read: the file is now %llu bytes (it shrank "
                       "while playing)", name_, static_cast<unsigned long long>(k), static_cast<unsigned long long>(len));
  }
  *timestamp_ns = get64(rec);
  *sequence = get64(rec + 8);
  return Status::Ok();
}

Status DtrawReader::refresh() {
  if (fd_ < 0) return make_status(StatusCode::kInvalidArgument, "replay: reader not open");
  uint64_t len = 0;
  DTRT_RETURN_IF_ERROR(file_length(fd_, name_, &len));
  // Only ever fewer frames: a recording that grows is not followed (its header was read once).
  const uint64_t frames = len < 64 ? 0 : (len - 64) / plan_.header.record_bytes;
  if (frames < plan_.frames) plan_.frames = frames;
  plan_.file_bytes = len;
  return Status::Ok();
}

}  // namespace dtrt
