#include "firmware/token_sink.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <new>

#include "host/output_file.h"

namespace dtrt {

namespace {

constexpr char kRingMagic[8] = {'D', 'T', 'R', 'I', 'N', 'G', '\0', '\0'};

size_t align64(size_t n) { return (n + 63) / 64 * 64; }

}  // namespace

uint64_t ring_checksum(const uint8_t* bytes, size_t n) {
  uint64_t h = 0xcbf29ce484222325ull;
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    uint64_t w;
    std::memcpy(&w, bytes + i, 8);
    h = (h ^ w) * 0x100000001b3ull;
    h ^= h >> 29;
  }
  for (; i < n; ++i) h = (h ^ bytes[i]) * 0x100000001b3ull;
  return h;
}

Status FileSink::open(const char* file, const char* dir) {
  const bool has_file = file && *file, has_dir = dir && *dir;
  if (has_file == has_dir) return make_status(StatusCode::kInvalidArgument, "file sink: give a file or a directory");
  if (has_file) {
    if (std::strlen(file) + 5 >= sizeof file_) return make_status(StatusCode::kInvalidArgument, "file sink: path too long");
    std::snprintf(file_, sizeof file_, "%s", file);
  } else {
    struct stat st;
    if (::stat(dir, &st) != 0 || !S_ISDIR(st.st_mode))
      return make_status(StatusCode::kIoError, "--out-dir %s: not a directory", dir);
    if (std::strlen(dir) + 32 >= sizeof dir_) return make_status(StatusCode::kInvalidArgument, "file sink: path too long");
    std::snprintf(dir_, sizeof dir_, "%s", dir);
  }
  return Status::Ok();
}

Status FileSink::publish(const TokenFileHeader& in, const void* payload, const TokenProvenance* provenance) {
  TokenFileHeader header = in;
  uint8_t prov[kTokenProvenanceBytes];  // on the stack: the loop makes no heap call
  if (provenance) {
    mark_token_provenance(&header);
    DTRT_RETURN_IF_ERROR(validate_token_provenance(*provenance, header.camera_valid));
    encode_token_provenance(*provenance, prov);
  }
  DTRT_RETURN_IF_ERROR(validate_token_header(header));
  if (file_[0]) std::snprintf(last_, sizeof last_, "%s", file_);
  else std::snprintf(last_, sizeof last_, "%s/tokens_%06llu.dtt", dir_, static_cast<unsigned long long>(header.frame_id));
  char tmp[sizeof last_ + 8];
  std::snprintf(tmp, sizeof tmp, "%s.tmp", last_);
  const int fd = ::open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return make_status(StatusCode::kIoError, "cannot create %s: %s", tmp, std::strerror(errno));
  uint8_t h[kTokenHeaderBytes];
  encode_token_header(header, h);
  bool ok = write_all_fd(fd, h, sizeof h) && (!provenance || write_all_fd(fd, prov, sizeof prov)) &&
            write_all_fd(fd, payload, token_payload_bytes(header));
  if (::close(fd) != 0) ok = false;
  if (!ok || ::rename(tmp, last_) != 0) {
    const int e = errno;
    ::unlink(tmp);
    return make_status(StatusCode::kIoError, "writing %s failed: %s", last_, std::strerror(e));
  }
  ++written_;
  return Status::Ok();
}

void FileSink::describe(char* buf, size_t n) const {
  if (file_[0]) std::snprintf(buf, n, "file %s (replaced every frame set)", file_);
  else std::snprintf(buf, n, "files %s/tokens_NNNNNN.dtt", dir_);
}

namespace {

// The segment's writer_pid, for messages (0 when it is too small to have a header).
uint32_t ring_writer_pid(int fd) {
  ShmRingHeader h;
  return ::pread(fd, &h, sizeof h, 0) == static_cast<ssize_t>(sizeof h) ? h.writer_pid : 0;
}

// Whether fd is still the file the name points to (it may have been unlinked and
// replaced between our open and our lock).
bool still_named(int fd, const char* name) {
  const int again = shm_open(name, O_RDONLY | O_CLOEXEC, 0);
  if (again < 0) return false;
  struct stat a, b;
  const bool same = fstat(fd, &a) == 0 && fstat(again, &b) == 0 && a.st_ino == b.st_ino && a.st_dev == b.st_dev;
  ::close(again);
  return same;
}

}  // namespace

// The ring protocol's ownership: the creator holds an exclusive flock on the segment for
// its whole life. A segment whose lock can be taken is stale (its writer died): it is
// unlinked (readers still mapping it keep their pages) and a new one is made; one whose
// lock is held is live and refused.
Status ShmRingSink::create_locked_segment(int* out_fd) {
  for (int attempt = 0; attempt < 8; ++attempt) {
    int fd = shm_open(name_, O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0 && errno != EEXIST) return make_status(StatusCode::kIoError, "--shm %s: shm_open: %s", name_, std::strerror(errno));
    const bool existed = fd < 0;
    if (existed && (fd = shm_open(name_, O_RDWR | O_CLOEXEC, 0)) < 0) {
      if (errno == ENOENT) continue;  // gone meanwhile: try again
      return make_status(StatusCode::kIoError, "--shm %s: an existing segment cannot be opened: %s", name_, std::strerror(errno));
    }
    if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
      const int e = errno;
      const uint32_t pid = ring_writer_pid(fd);
      ::close(fd);
      if (e == EWOULDBLOCK)
        return make_status(StatusCode::kIoError, "--shm %s: a live ring of that name is in use (writer pid %u); stop it "
                           "or choose another --shm name", name_, pid);
      return make_status(StatusCode::kIoError, "--shm %s: flock: %s", name_, std::strerror(e));
    }
    if (existed) {  // ours to reclaim: replace it rather than truncate pages a reader may map
      std::fprintf(stderr, "drivetok: --shm %s: reclaiming a stale ring (writer pid %u is gone)\n", name_, ring_writer_pid(fd));
      shm_unlink(name_);
      ::close(fd);
      continue;
    }
    if (!still_named(fd, name_)) {
      ::close(fd);
      continue;
    }
    *out_fd = fd;
    return Status::Ok();
  }
  return make_status(StatusCode::kIoError, "--shm %s: the name kept changing under us (another writer starting?)", name_);
}

Status ShmRingSink::open(const char* name, uint32_t slots, size_t payload_bytes) {
  close();
  if (!name || name[0] != '/' || std::strchr(name + 1, '/') || std::strlen(name) < 2 || std::strlen(name) >= sizeof name_)
    return make_status(StatusCode::kInvalidArgument, "--shm %s: the name must look like /drivetok (one leading slash)",
                       name ? name : "(null)");
  if (slots < 2 || slots > 256) return make_status(StatusCode::kInvalidArgument, "--shm-slots %u: 2..256", slots);
  if (payload_bytes > (size_t{1} << 30))
    return make_status(StatusCode::kInvalidArgument, "--shm %s: %zu payload bytes per slot, at most 1 GiB", name, payload_bytes);
  std::snprintf(name_, sizeof name_, "%s", name);
  slots_ = slots;
  payload_bytes_ = payload_bytes;
  slot_bytes_ = static_cast<uint32_t>(align64(sizeof(ShmSlotHeader) + kTokenHeaderBytes + payload_bytes));
  bytes_ = sizeof(ShmRingHeader) + static_cast<size_t>(slots) * slot_bytes_;
  int fd = -1;
  DTRT_RETURN_IF_ERROR(create_locked_segment(&fd));
  // Reserve every page now: on a full /dev/shm this is ENOSPC here, not SIGBUS at the first touch.
  const int e = posix_fallocate(fd, 0, static_cast<off_t>(bytes_));
  if (e != 0) {
    shm_unlink(name_);
    ::close(fd);
    return make_status(StatusCode::kIoError, "--shm %s: cannot reserve %zu bytes of shared memory: %s", name_, bytes_,
                       std::strerror(e));
  }
  void* m = mmap(nullptr, bytes_, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  if (m == MAP_FAILED) {
    const int me = errno;
    shm_unlink(name_);
    ::close(fd);
    return make_status(StatusCode::kIoError, "--shm %s: mmap: %s", name_, std::strerror(me));
  }
  lock_fd_ = fd;  // kept open: the lock lives as long as the ring
  base_ = static_cast<uint8_t*>(m);
  init_segment();
  return Status::Ok();
}

void ShmRingSink::init_segment() {
  std::memset(base_, 0, bytes_);  // the pages are reserved; this maps them in now rather than in the loop
  ShmRingHeader* h = new (base_) ShmRingHeader();
  std::memcpy(h->magic, kRingMagic, 8);
  h->version = kShmRingVersion;
  h->header_bytes = sizeof(ShmRingHeader);
  h->slot_count = slots_;
  h->slot_bytes = slot_bytes_;
  h->payload_bytes = static_cast<uint32_t>(payload_bytes_);
  h->writer_pid = static_cast<uint32_t>(getpid());
  for (uint32_t i = 0; i < slots_; ++i) new (base_ + sizeof(ShmRingHeader) + static_cast<size_t>(i) * slot_bytes_) ShmSlotHeader();
  h->published.store(0, std::memory_order_relaxed);
  h->state.store(1, std::memory_order_release);
  next_ = 0;
}

Status ShmRingSink::publish(const TokenFileHeader& in, const void* payload, const TokenProvenance*) {
  if (!base_) return make_status(StatusCode::kInvalidArgument, "shm ring not open");
  TokenFileHeader header = in;  // a slot holds the 64-byte header: version 2, whatever a file would be
  if (header.version >= kTokenProvenanceVersion)
    header.version = kTokenFrameHeaderVersion, header.header_bytes = kTokenHeaderBytes;
  DTRT_RETURN_IF_ERROR(validate_token_header(header));
  if (token_payload_bytes(header) != payload_bytes_)
    return make_status(StatusCode::kShapeMismatch, "shm ring %s: %zu payload bytes, the ring holds %zu", name_,
                       token_payload_bytes(header), payload_bytes_);
  const uint64_t k = next_++;
  uint8_t* slot = base_ + sizeof(ShmRingHeader) + static_cast<size_t>(k % slots_) * slot_bytes_;
  ShmSlotHeader* sh = reinterpret_cast<ShmSlotHeader*>(slot);
  uint8_t* data = slot + sizeof(ShmSlotHeader);
  sh->seq.store(2 * k + 1, std::memory_order_relaxed);
  std::atomic_thread_fence(std::memory_order_release);
  encode_token_header(header, data);
  std::memcpy(data + kTokenHeaderBytes, payload, payload_bytes_);
  sh->frame_index = k;
  sh->checksum = ring_checksum(data, kTokenHeaderBytes + payload_bytes_);
  sh->seq.store(2 * k + 2, std::memory_order_release);
  reinterpret_cast<ShmRingHeader*>(base_)->published.store(k + 1, std::memory_order_release);
  return Status::Ok();
}

void ShmRingSink::close() {
  if (!base_) return;
  reinterpret_cast<ShmRingHeader*>(base_)->state.store(2, std::memory_order_release);
  munmap(base_, bytes_);
  shm_unlink(name_);  // while we still hold the lock: the name cannot be someone else's yet
  ::close(lock_fd_);
  lock_fd_ = -1;
  base_ = nullptr;
}

void ShmRingSink::describe(char* buf, size_t n) const {
  std::snprintf(buf, n, "shared-memory ring %s (%u slots of %u bytes)", name_, slots_, slot_bytes_);
}

namespace {

// The fixed part of a ring header, copied out once (the writer, or anyone with write
// access to the segment, could change the live bytes after we validated them).
struct RingFixed {
  char magic[8];
  uint32_t version, header_bytes, slot_count, slot_bytes, payload_bytes, writer_pid;
};
static_assert(sizeof(RingFixed) == 32, "RingFixed is the start of ShmRingHeader");

}  // namespace

Status ShmRingReader::open(const char* name) {
  close();
  const int fd = shm_open(name, O_RDONLY | O_CLOEXEC, 0);
  if (fd < 0) return make_status(StatusCode::kIoError, "shm_open %s: %s", name, std::strerror(errno));
  struct stat st;
  if (fstat(fd, &st) != 0 || st.st_size < static_cast<off_t>(sizeof(ShmRingHeader))) {
    ::close(fd);
    return make_status(StatusCode::kInvalidArgument, "%s: not a token ring (too small)", name);
  }
  const size_t bytes = static_cast<size_t>(st.st_size);
  void* m = mmap(nullptr, bytes, PROT_READ, MAP_SHARED, fd, 0);
  ::close(fd);
  if (m == MAP_FAILED) return make_status(StatusCode::kIoError, "mmap %s: %s", name, std::strerror(errno));
  const Status s = attach(static_cast<const uint8_t*>(m), bytes);
  if (!s.ok()) {
    munmap(m, bytes);
    return make_status(s.code, "%s: %s", name, s.message + std::strlen(status_code_name(s.code)) + 2);
  }
  mapped_ = true;
  return Status::Ok();
}

Status ShmRingReader::attach(const uint8_t* base, size_t bytes) {
  close();
  if (bytes < sizeof(ShmRingHeader)) return make_status(StatusCode::kInvalidArgument, "not a token ring (too small)");
  RingFixed f;
  std::memcpy(&f, base, sizeof f);
  const uint64_t need_slot = uint64_t{sizeof(ShmSlotHeader)} + kTokenHeaderBytes + f.payload_bytes;
  if (std::memcmp(f.magic, kRingMagic, 8) != 0 || f.version != kShmRingVersion || f.header_bytes != sizeof(ShmRingHeader))
    return make_status(StatusCode::kInvalidArgument, "not a version-%u token ring", kShmRingVersion);
  if (f.slot_count == 0 || f.slot_count > 4096 || f.slot_bytes % 64 != 0 || f.slot_bytes < need_slot ||
      f.payload_bytes == 0 || sizeof(ShmRingHeader) + uint64_t{f.slot_count} * f.slot_bytes > bytes)
    return make_status(StatusCode::kInvalidArgument, "token ring of %u slots of %u bytes for %u payload bytes does not fit "
                       "its %zu bytes", f.slot_count, f.slot_bytes, f.payload_bytes, bytes);
  base_ = base;
  bytes_ = bytes;
  hdr_ = reinterpret_cast<const ShmRingHeader*>(base);
  slots_ = f.slot_count, slot_bytes_ = f.slot_bytes, payload_bytes_ = f.payload_bytes;
  return Status::Ok();
}

void ShmRingReader::close() {
  if (base_ && mapped_) munmap(const_cast<uint8_t*>(base_), bytes_);
  base_ = nullptr;
  hdr_ = nullptr;
  mapped_ = false;
  slots_ = slot_bytes_ = payload_bytes_ = 0;
}

// A consistent copy of frame set k must also agree with the ring it came from: the slot
// says it holds k, and its token header describes exactly payload_bytes_ of tokens. A slot
// carries the 64-byte header only (version 1 or 2, never a file's provenance block).
Status ShmRingReader::check_copy(uint64_t k, uint64_t frame_index, const uint8_t* out) const {
  TokenFileHeader h;
  Status s = decode_token_header(out, kTokenHeaderBytes, &h);
  if (s.ok() && h.header_bytes != kTokenHeaderBytes)
    s = make_status(StatusCode::kInvalidArgument, "a ring slot holds a %u-byte header", h.header_bytes);
  if (frame_index != k || !s.ok() || token_payload_bytes(h) != payload_bytes_)
    return make_status(StatusCode::kInvalidArgument, "ring: frame set %llu: the slot holds frame %llu with %zu payload "
                       "bytes, the ring's header says %u (%s)", static_cast<unsigned long long>(k),
                       static_cast<unsigned long long>(frame_index), s.ok() ? token_payload_bytes(h) : 0, payload_bytes_,
                       s.ok() ? "header valid" : s.message);
  return Status::Ok();
}

Status ShmRingReader::read_latest(uint64_t* last_index, uint8_t* out, size_t out_bytes, bool* got, uint64_t* torn) {
  *got = false;
  if (!hdr_) return make_status(StatusCode::kInvalidArgument, "ring reader not open");
  const size_t n = kTokenHeaderBytes + payload_bytes_;
  if (out_bytes < n) return make_status(StatusCode::kInvalidArgument, "ring reader: buffer of %zu < %zu bytes", out_bytes, n);
  for (int attempt = 0; attempt < 100; ++attempt) {
    const uint64_t p = hdr_->published.load(std::memory_order_acquire);
    if (p == 0) return Status::Ok();
    const uint64_t k = p - 1;
    if (*last_index != UINT64_MAX && k <= *last_index) return Status::Ok();
    const uint8_t* slot = base_ + sizeof(ShmRingHeader) + static_cast<size_t>(k % slots_) * slot_bytes_;
    const ShmSlotHeader* sh = reinterpret_cast<const ShmSlotHeader*>(slot);
    const uint64_t s1 = sh->seq.load(std::memory_order_acquire);
    if (s1 != 2 * k + 2) {  // being rewritten for a newer frame set: look again
      if (torn) ++*torn;
      continue;
    }
    std::memcpy(out, slot + sizeof(ShmSlotHeader), n);
    const uint64_t sum = sh->checksum, frame_index = sh->frame_index;
    std::atomic_thread_fence(std::memory_order_acquire);
    const uint64_t s2 = sh->seq.load(std::memory_order_relaxed);
    if (s2 != s1) {
      if (torn) ++*torn;
      continue;
    }
    if (ring_checksum(out, n) != sum)
      return make_status(StatusCode::kInternal, "ring: frame set %llu passed the seqlock but fails its checksum",
                         static_cast<unsigned long long>(k));
    DTRT_RETURN_IF_ERROR(check_copy(k, frame_index, out));
    *last_index = k;
    *got = true;
    return Status::Ok();
  }
  return Status::Ok();  // the writer kept lapping us; try again later
}

}  // namespace dtrt
