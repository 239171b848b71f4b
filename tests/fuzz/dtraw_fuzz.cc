// libFuzzer target: the .dtraw recording reader (firmware/dtraw_reader.h) — the header
// checks, the bounds taken from the file's length, and pread of every whole frame — on
// the input as a file (a memfd). Any plan it accepts must keep every frame inside the
// file and fit the buffer its own sizes ask for.
#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <vector>

#include "firmware/dtraw_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const int fd = memfd_create("dtraw-fuzz", MFD_CLOEXEC);
  if (fd < 0) return 0;
  if (size && write(fd, data, size) != static_cast<ssize_t>(size)) {
    close(fd);
    return 0;
  }
  dtrt::DtrawReader r;
  if (!r.open_fd(fd, "fuzz.dtraw").ok()) return 0;  // open_fd owns fd, closed on failure too
  const dtrt::DtrawPlan& p = r.plan();
  if (64 + p.frames * p.header.record_bytes + p.tail_bytes != size) std::abort();  // bounds not from the file
  if (p.header.frame_bytes < dtrt::image_plane_bytes(p.layout, 0)) std::abort();
  std::vector<uint8_t> frame(p.header.frame_bytes);
  for (uint64_t k = 0; k < p.frames && k < 64; ++k) {
    uint64_t ts = 0, seq = 0;
    if (!r.read_frame(k, frame.data(), frame.size(), &ts, &seq).ok()) std::abort();  // a whole frame must read
  }
  return 0;
}
