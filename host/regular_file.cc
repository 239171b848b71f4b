#include "host/regular_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <new>

namespace dtrt {

namespace {

const char* kind_of(mode_t m) {
  if (S_ISDIR(m)) return "a directory";
  if (S_ISFIFO(m)) return "a pipe";
  if (S_ISCHR(m) || S_ISBLK(m)) return "a device";
  if (S_ISSOCK(m)) return "a socket";
  return "not a plain file";
}

}  // namespace

Status RegularFile::error(const char* why) const {
  return make_status(StatusCode::kIoError, "cannot read %s%s'%s': %s", what_.c_str(), what_.empty() ? "" : " ",
                     path_.c_str(), why);
}

RegularFile::~RegularFile() {
  if (fd_ >= 0) ::close(fd_);
}

Status RegularFile::open(const std::string& path, uint64_t max_bytes, const char* what) {
  path_ = path;
  what_ = what ? what : "";
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd_ < 0) return error(std::strerror(errno));
  struct stat sb;
  if (::fstat(fd_, &sb) != 0) return error(std::strerror(errno));
  if (!S_ISREG(sb.st_mode)) {
    char why[64];
    std::snprintf(why, sizeof why, "not a regular file (%s)", kind_of(sb.st_mode));
    return error(why);
  }
  size_ = static_cast<uint64_t>(sb.st_size);
  if (size_ > max_bytes || size_ > static_cast<uint64_t>(SIZE_MAX / 2)) {
    char why[64];
    std::snprintf(why, sizeof why, "larger than %llu bytes", static_cast<unsigned long long>(max_bytes));
    return error(why);
  }
  return Status::Ok();
}

Status RegularFile::read_all(void* dst) {
  char* p = static_cast<char*>(dst);
  uint64_t done = 0;
  while (done < size_) {
    const ssize_t n = ::pread(fd_, p + done, static_cast<size_t>(size_ - done), static_cast<off_t>(done));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return error(std::strerror(errno));
    if (n == 0) return error("changed while it was read (shorter than its size)");
    done += static_cast<uint64_t>(n);
  }
  char extra;
  ssize_t n;
  while ((n = ::pread(fd_, &extra, 1, static_cast<off_t>(size_))) < 0 && errno == EINTR) {
  }
  if (n != 0) return error(n < 0 ? std::strerror(errno) : "changed while it was read (grew)");
  return Status::Ok();
}

Status read_regular_file(const std::string& path, std::vector<uint8_t>* out, uint64_t max_bytes, const char* what) {
  try {
    return read_regular_file_into(path, max_bytes, what, [out](size_t n) {
      out->assign(n, 0);
      return static_cast<void*>(out->data());
    });
  } catch (const std::bad_alloc&) {
    return make_status(StatusCode::kIoError, "cannot read '%s': out of memory", path.c_str());
  }
}

Status read_regular_file(const std::string& path, std::string* out, uint64_t max_bytes, const char* what) {
  try {
    return read_regular_file_into(path, max_bytes, what, [out](size_t n) {
      out->assign(n, '\0');
      return static_cast<void*>(&(*out)[0]);
    });
  } catch (const std::bad_alloc&) {
    return make_status(StatusCode::kIoError, "cannot read '%s': out of memory", path.c_str());
  }
}

}  // namespace dtrt
