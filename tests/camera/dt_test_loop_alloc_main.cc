// Counts heap calls in the drivetok frame loop after start-up: the real program
// (firmware/drivetok_app.cc, same options) with the process's malloc family and operator
// new/delete replaced by counting wrappers (tests/lib/heap_hooks.h). Counting
// starts when every source streams, the tokenizer is initialised and the sinks are open,
// and stops after the last frame set, so sources (frame sync, V4L2 DQBUF/QBUF,
// synthetic rendering, replay), preprocessing, the tokenizer and the sinks (files, the
// shared-memory ring, raw recording) are all inside it.
//   dt-test-loop-alloc [drivetok options]
// Paths /fake/video0 … /fake/video7 are fake V4L2 devices (tests/camera/fake_v4l2.h):
// even numbers single-planar YUYV, odd numbers multi-planar NV12M, 200 fps.
// Exits 1 when drivetok fails or any heap call was counted.
#include <cstdio>
#include <cstdlib>

#include "firmware/drivetok_app.h"
#include "tests/camera/fake_v4l2.h"
#include "tests/lib/heap_hooks.h"

namespace {
long g_sets = 0;
long g_calls = 0;
void on_started(void*) { heap_counting(true); }
void on_finished(void*, long sets) {
  g_calls = heap_counting(false);
  g_sets = sets;
}
}  // namespace

int main(int argc, char** argv) {
  if (!heap_counter_sees_calls("loop-alloc")) return 1;
  static dtrt::testing::FakeV4l2 fake;
  for (int i = 0; i < 8; ++i) {
    dtrt::testing::FakeDeviceConfig cfg;
    cfg.mplane = i % 2 == 1;
    cfg.formats = {cfg.mplane ? static_cast<uint32_t>(V4L2_PIX_FMT_NV12M) : static_cast<uint32_t>(V4L2_PIX_FMT_YUYV)};
    cfg.width = 320, cfg.height = 180;
    cfg.period_ns = 5000000;
    char path[32];
    std::snprintf(path, sizeof path, "/fake/video%d", i);
    fake.add(path, cfg);
  }
  dtrt::DrivetokHooks hooks;
  hooks.started = on_started;
  hooks.finished = on_finished;
  hooks.v4l2 = &fake;
  const int rc = dtrt::drivetok_main(argc, argv, &hooks);
  const long calls = g_calls + heap_counting(false);  // + any after `finished`, had it not run
  std::printf("loop-alloc: drivetok exit %d; heap calls during %ld frame set(s) after start-up: %ld\n", rc, g_sets, calls);
  if (rc != 0) return 1;
  if (g_sets == 0) {
    std::printf("loop-alloc: FAIL (no frame set ran)\n");
    return 1;
  }
  return calls == 0 ? 0 : 1;
}
