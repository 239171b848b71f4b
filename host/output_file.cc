#include "host/output_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace dtrt {

namespace {

Status io_error(const std::string& path, int err) {
  return make_status(StatusCode::kIoError, "cannot write '%s': %s", path.c_str(), std::strerror(err));
}

// "dir/" of "dir/name" ("" for a bare name: the working directory), and "name".
void split_path(const std::string& path, std::string* dir, std::string* name) {
  const size_t slash = path.rfind('/');
  *dir = slash == std::string::npos ? "" : path.substr(0, slash + 1);
  *name = slash == std::string::npos ? path : path.substr(slash + 1);
}

// A new file "dir/.name.tmp.PID.N", created (never opened: O_EXCL, O_NOFOLLOW) with the
// mode a new file gets; -1 and errno set when no name could be created.
int create_temp(const std::string& dir, const std::string& name, std::string* tmp) {
  static std::atomic<unsigned> counter{0};
  for (int attempt = 0; attempt < 100; ++attempt) {
    *tmp = dir + "." + name + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
    const int fd = ::open(tmp->c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0666);
    if (fd >= 0 || errno != EEXIST) return fd;
  }
  return -1;
}

// The directory entry of the rename reaches the disk only with the directory's fsync.
bool fsync_directory(const std::string& dir) {
  const int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return false;
  // Some file systems cannot fsync a directory (EINVAL): the rename itself has happened.
  const bool ok = ::fsync(fd) == 0 || errno == EINVAL;
  ::close(fd);
  return ok;
}

// An existing regular target keeps its permission bits (a 0600 key file stays 0600).
void keep_mode(const std::string& path, int fd) {
  struct stat sb;
  if (::stat(path.c_str(), &sb) == 0 && S_ISREG(sb.st_mode)) (void)::fchmod(fd, sb.st_mode & 07777);
}

// A target that exists and is not a regular file (/dev/null, /dev/stdout, a FIFO) is
// written in place: renaming a temporary file over it would replace the device itself.
Status write_in_place(const std::string& path, const FileBodyWriter& body) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_NOCTTY | O_CLOEXEC);
  if (fd < 0) return io_error(path, errno);
  errno = 0;
  bool ok = body(fd);
  int err = errno ? errno : EIO;
  if (::close(fd) != 0 && ok) ok = false, err = errno;
  return ok ? Status::Ok() : io_error(path, err);
}

}  // namespace

bool write_all_fd(int fd, const void* data, size_t size) {
  const char* p = static_cast<const char*>(data);
  while (size > 0) {
    const ssize_t n = ::write(fd, p, size);
    if (n < 0 && errno == EINTR) continue;
    if (n == 0) errno = ENOSPC;  // write(2) returns 0 only when nothing more fits
    if (n <= 0) return false;
    p += n, size -= static_cast<size_t>(n);
  }
  return true;
}

Status write_whole_file(const std::string& path, const FileBodyWriter& body) {
  if (path.empty() || path.back() == '/') return io_error(path, EISDIR);
  struct stat sb;
  if (::stat(path.c_str(), &sb) == 0 && !S_ISREG(sb.st_mode))
    return S_ISDIR(sb.st_mode) ? io_error(path, EISDIR) : write_in_place(path, body);
  std::string dir, name, tmp;
  split_path(path, &dir, &name);
  const int fd = create_temp(dir, name, &tmp);
  if (fd < 0) return io_error(path, errno);
  keep_mode(path, fd);
  errno = 0;
  bool ok = body(fd) && ::fsync(fd) == 0;
  int err = errno ? errno : EIO;
  if (::close(fd) != 0 && ok) ok = false, err = errno;  // NFS reports a failed write here
  if (ok && ::rename(tmp.c_str(), path.c_str()) != 0) ok = false, err = errno;
  if (!ok) {
    ::unlink(tmp.c_str());
    return io_error(path, err);
  }
  if (!fsync_directory(dir)) return io_error(path, errno);
  return Status::Ok();
}

Status write_whole_file(const std::string& path, const void* data, size_t size) {
  return write_whole_file(path, [data, size](int fd) { return write_all_fd(fd, data, size); });
}

Status refuse_output_over_inputs(const std::string& out, const std::vector<std::string>& inputs) {
  if (out.empty()) return Status::Ok();
  struct stat so;
  const bool out_exists = ::stat(out.c_str(), &so) == 0;
  char out_real[PATH_MAX];
  const bool out_resolved = ::realpath(out.c_str(), out_real) != nullptr;
  for (const std::string& in : inputs) {
    if (in.empty()) continue;
    struct stat si;
    char in_real[PATH_MAX];
    const bool same_inode = out_exists && ::stat(in.c_str(), &si) == 0 && si.st_dev == so.st_dev &&
                            si.st_ino == so.st_ino;
    const bool same_path = out_resolved && ::realpath(in.c_str(), in_real) && std::strcmp(in_real, out_real) == 0;
    if (same_inode || same_path || in == out)
      return make_status(StatusCode::kInvalidArgument, "output '%s' is the input '%s': choose another output path",
                         out.c_str(), in.c_str());
  }
  return Status::Ok();
}

}  // namespace dtrt
