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
#include "host/cli.h"

using namespace dtrt;

namespace {

struct Args {
  std::string name;
  long count = 0, timeout_ms = 10000, poll_us = 1000;
  bool quiet = false;
};

int parse_args(int argc, char** argv, Args* a) {
  Cli cli("dt-token-reader", "Reads drivetok's shared-memory token ring from another process, as a consumer would.");
  cli.text("--shm", &a->name, "NAME", "the ring drivetok publishes (drivetok --shm NAME)").required();
  cli.number("--count", &a->count, 0L, 1L << 40, "frame sets to read (0: until the writer stops or the timeout)");
  cli.number("--timeout-ms", &a->timeout_ms, 1L, 1L << 40, "give up when nothing arrives for this long");
  cli.number("--poll-us", &a->poll_us, 1L, 10000000L, "pause between polls");
  cli.flag("--quiet", &a->quiet, "no line per frame set");
  return cli.parse(argc, argv);
}

// Checks one copied frame set (header, finite tokens) and prints its line.
Status check_frame(const ShmRingReader& rd, const std::vector<uint8_t>& buf, uint64_t index, bool quiet) {
  TokenFileHeader h;
  const Status st = decode_token_header(buf.data(), buf.size(), &h);
  if (!st.ok()) return make_status(st.code, "frame set %llu: %s", static_cast<unsigned long long>(index), st.message);
  const float* t = reinterpret_cast<const float*>(buf.data() + kTokenHeaderBytes);
  const size_t n = rd.payload_bytes() / sizeof(float);
  double sum = 0, sq = 0;
  bool finite = true;
  for (size_t i = 0; i < n; ++i) {
    finite = finite && std::isfinite(t[i]);
    sum += t[i], sq += static_cast<double>(t[i]) * t[i];
  }
  if (!h.frame_ok) {  // the writer flagged a frame fault: not a scene, but not a broken ring either
    if (!quiet)
      std::printf("dt-token-reader: set %llu cameras 0x%02x frame fault (frame_ok = 0, non-finite tokens): skipped\n",
                  static_cast<unsigned long long>(h.frame_id), h.camera_valid);
    return Status::Ok();
  }
  if (!finite)
    return make_status(StatusCode::kInvalidArgument, "frame set %llu has non-finite tokens but frame_ok = 1",
                       static_cast<unsigned long long>(h.frame_id));
  const double mean = sum / static_cast<double>(n);
  const double age_ms = static_cast<double>(monotonic_ns() - h.capture_timestamp_ns) * 1e-6;
  if (!quiet)
    std::printf("dt-token-reader: set %llu cameras 0x%02x age %.1f ms tokens [32 x 32 x %u] mean %.4f std %.4f\n",
                static_cast<unsigned long long>(h.frame_id), h.camera_valid, age_ms, h.channels, mean,
                std::sqrt(std::max(0.0, sq / static_cast<double>(n) - mean * mean)));
  return Status::Ok();
}

int fail(const Status& st, int rc) {
  std::fprintf(stderr, "dt-token-reader: %s\n", st.message);
  return rc;
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  if (const int rc = parse_args(argc, argv, &a); rc != kCliContinue) return rc;
  const uint64_t t_end = monotonic_ns() + static_cast<uint64_t>(a.timeout_ms) * 1000000ull;
  ShmRingReader rd;
  Status st;
  while (!(st = rd.open(a.name.c_str())).ok()) {  // the writer may not have started yet
    if (monotonic_ns() > t_end) return fail(st, 3);
    usleep(static_cast<useconds_t>(a.poll_us));
  }
  std::vector<uint8_t> buf(kTokenHeaderBytes + rd.payload_bytes());
  uint64_t last = UINT64_MAX, torn = 0;
  long got_n = 0;
  while (a.count == 0 || got_n < a.count) {
    bool got = false;
    if (!(st = rd.read_latest(&last, buf.data(), buf.size(), &got, &torn)).ok()) return fail(st, kExitError);
    if (!got) {
      if (rd.writer_stopped() && rd.published() == (last == UINT64_MAX ? 0 : last + 1)) break;
      if (monotonic_ns() > t_end) break;
      usleep(static_cast<useconds_t>(a.poll_us));
      continue;
    }
    if (!(st = check_frame(rd, buf, last, a.quiet)).ok()) return fail(st, kExitError);
    ++got_n;
  }
  std::printf("dt-token-reader: %ld frame set(s) read, %llu torn copies discarded%s\n", got_n,
              static_cast<unsigned long long>(torn), rd.writer_stopped() ? ", writer stopped" : "");
  return got_n > 0 && (a.count == 0 || got_n >= a.count || rd.writer_stopped()) ? 0 : 3;
}
