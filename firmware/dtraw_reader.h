// Reading a .dtraw recording (firmware/dtraw.h) safely while another process may change
// it: every read is a pread(2) into the caller's buffer — no mmap, so a file that shrinks
// under the player gives a short read (an error the player reports), never SIGBUS.
//   - The bounds come from the file: the frame count is what fstat's length holds, not
//     what the header would imply; every size product is checked in 64 bits.
//   - A partial last record (disk full, the recorder killed) is left out: the whole
//     frames before it replay, and tail_bytes() says how much was ignored (warn).
//   - refresh() re-reads the length (after a short read) and lowers the frame count.
// No allocation after open(); the caller owns the frame buffers.
#pragma once
#include <cstddef>
#include <cstdint>

#include "firmware/dtraw.h"

namespace dtrt {

// What a header and a file length say: the layout, the whole records, the tail.
struct DtrawPlan {
  ImageLayout layout;
  DtrawHeader header{};
  uint64_t file_bytes = 0, frames = 0, tail_bytes = 0;
};
// The 64 header bytes and the file's length (fstat) -> the plan; zero whole records is an error.
Status plan_dtraw(const uint8_t* header, size_t header_size, uint64_t file_bytes, DtrawPlan* out);

class DtrawReader {
 public:
  ~DtrawReader() { close(); }
  Status open(const char* path);  // messages name the path
  Status open_fd(int fd, const char* name);  // takes ownership of fd
  void close();
  bool is_open() const { return fd_ >= 0; }
  const DtrawPlan& plan() const { return plan_; }
  // Record k's frame (header.frame_bytes bytes) into dst, and its recorded timestamp and
  // sequence. A short read (the file shrank) is kIoError naming the frame and the length.
  Status read_frame(uint64_t k, uint8_t* dst, size_t dst_bytes, uint64_t* timestamp_ns, uint64_t* sequence);
  // Re-reads the file's length: plan().frames becomes the whole records it now holds.
  Status refresh();

 private:
  int fd_ = -1;
  DtrawPlan plan_;
  char name_[128] = {0};
};

}  // namespace dtrt
