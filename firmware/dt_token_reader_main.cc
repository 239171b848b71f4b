// dt-token-reader: a consumer of drivetok's shared-memory token ring (drivetok --shm NAME),
// the way a VLA or world model in another process would read the scene tokens. Polls the
// ring, copies each new frame set out under the seqlock (firmware/token_sink.h), checks
// it, and prints one line per frame set: id, cameras, age since capture, token stats.
//   dt-token-reader --shm NAME [--count N] [--timeout-ms T] [--poll-us U] [--quiet]
// Exits 0 after N frame sets (or when the writer stops, if it read at least one),
// 1 on a bad ring or a frame that fails its checksum, 3 when nothing arrived in time.
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "firmware/camera_source.h"
#include "firmware/token_sink.h"

using namespace dtrt;

int main(int argc, char** argv) {
  std::string name;
  long count = 0, timeout_ms = 10000, poll_us = 1000;
  bool quiet = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--quiet") {
      quiet = true;
      continue;
    }
    if (i + 1 >= argc) break;
    const char* v = argv[++i];
    if (a == "--shm") name = v;
    else if (a == "--count") count = std::strtol(v, nullptr, 10);
    else if (a == "--timeout-ms") timeout_ms = std::strtol(v, nullptr, 10);
    else if (a == "--poll-us") poll_us = std::strtol(v, nullptr, 10);
    else name.clear(), i = argc;
  }
  if (name.empty() || count < 0 || timeout_ms <= 0 || poll_us <= 0) {
    std::fprintf(stderr, "usage: dt-token-reader --shm NAME [--count N] [--timeout-ms T] [--poll-us U] [--quiet]\n");
    return 2;
  }
  const uint64_t t_end = monotonic_ns() + static_cast<uint64_t>(timeout_ms) * 1000000ull;
  ShmRingReader rd;
  Status st;
  while (!(st = rd.open(name.c_str())).ok()) {  // the writer may not have started yet
    if (monotonic_ns() > t_end) {
      std::fprintf(stderr, "dt-token-reader: %s\n", st.message);
      return 3;
    }
    usleep(static_cast<useconds_t>(poll_us));
  }
  std::vector<uint8_t> buf(kTokenHeaderBytes + rd.payload_bytes());
  uint64_t last = UINT64_MAX, torn = 0;
  long got_n = 0;
  while (count == 0 || got_n < count) {
    bool got = false;
    if (!(st = rd.read_latest(&last, buf.data(), buf.size(), &got, &torn)).ok()) {
      std::fprintf(stderr, "dt-token-reader: %s\n", st.message);
      return 1;
    }
    if (!got) {
      if (rd.writer_stopped() && rd.published() == (last == UINT64_MAX ? 0 : last + 1)) break;
      if (monotonic_ns() > t_end) break;
      usleep(static_cast<useconds_t>(poll_us));
      continue;
    }
    TokenFileHeader h;
    if (!(st = decode_token_header(buf.data(), buf.size(), &h)).ok()) {
      std::fprintf(stderr, "dt-token-reader: frame set %llu: %s\n", static_cast<unsigned long long>(last), st.message);
      return 1;
    }
    const float* t = reinterpret_cast<const float*>(buf.data() + kTokenHeaderBytes);
    const size_t n = rd.payload_bytes() / sizeof(float);
    double sum = 0, sq = 0;
    bool finite = true;
    for (size_t i = 0; i < n; ++i) {
      finite = finite && std::isfinite(t[i]);
      sum += t[i], sq += static_cast<double>(t[i]) * t[i];
    }
    if (!finite) {
      std::fprintf(stderr, "dt-token-reader: frame set %llu has non-finite tokens\n", static_cast<unsigned long long>(h.frame_id));
      return 1;
    }
    const double mean = sum / static_cast<double>(n);
    const double age_ms = static_cast<double>(monotonic_ns() - h.capture_timestamp_ns) * 1e-6;
    if (!quiet)
      std::printf("dt-token-reader: set %llu cameras 0x%02x age %.1f ms tokens [32 x 32 x %u] mean %.4f std %.4f\n",
                  static_cast<unsigned long long>(h.frame_id), h.camera_valid, age_ms, h.channels, mean,
                  std::sqrt(std::max(0.0, sq / static_cast<double>(n) - mean * mean)));
    ++got_n;
  }
  std::printf("dt-token-reader: %ld frame set(s) read, %llu torn copies discarded%s\n", got_n,
              static_cast<unsigned long long>(torn), rd.writer_stopped() ? ", writer stopped" : "");
  return got_n > 0 && (count == 0 || got_n >= count || rd.writer_stopped()) ? 0 : 3;
}
