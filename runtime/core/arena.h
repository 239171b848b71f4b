// The one memory region the runtime uses, supplied by the caller (a static array on an
// ECU). Two ends, as in TFLite Micro: persistent data (geometry, positional encodings,
// the tile schedule) is taken from the tail at init and lives as long as the runtime;
// the head holds the planned region, where the planner places every intermediate tensor.
// Three 64-byte guard canaries — before the planned region, between it and the persistent
// data, and after the persistent data — are checked after every frame, so a kernel that
// writes outside its region is caught as an error instead of corrupting silently.
#pragma once
#include <cstddef>
#include <cstdint>

namespace dtrt {

constexpr size_t kArenaAlign = 64;  // cache line; also what SIMD kernels assume

inline size_t align_up(size_t n, size_t a = kArenaAlign) { return (n + a - 1) / a * a; }

class Arena {
 public:
  // `base` need not be aligned; the usable region starts at the first aligned byte.
  void reset(uint8_t* base, size_t bytes);

  // Takes `bytes` (rounded up to 64) from the tail. Returns nullptr when the tail
  // would run into the planned region: the caller turns that into kArenaTooSmall.
  void* alloc_persistent(size_t bytes);
  // Reserves the head for the planned region; fails (false) if it does not fit.
  bool reserve_planned(size_t bytes);

  uint8_t* planned_base() const { return begin_; }
  size_t planned_bytes() const { return planned_; }
  size_t persistent_bytes() const { return static_cast<size_t>(end_ - tail_); }
  size_t capacity() const { return static_cast<size_t>(end_ - begin_); }
  bool contains(const void* p, size_t bytes) const;

  // Fill the canaries (after the persistent data and the planned size are fixed) and
  // check them (after each frame).
  void arm_canaries();
  bool canaries_intact() const;

  // What the caller must give so that an arena with these needs fits, whatever the
  // alignment of its base: the aligned sizes, the three canaries, one alignment of slack.
  static size_t bytes_needed(size_t planned, size_t persistent) {
    return align_up(planned) + align_up(persistent) + 3 * kCanaryBytes + kArenaAlign - 1;
  }
  static constexpr size_t kCanaryBytes = 64;

 private:
  uint8_t* canary(int i) const;  // 0: before planned, 1: after planned, 2: after persistent
  uint8_t* begin_ = nullptr;  // aligned start of the planned region (after canary 0)
  uint8_t* end_ = nullptr;    // aligned-down end, before canary 2
  uint8_t* tail_ = nullptr;   // lowest persistent byte so far
  size_t planned_ = 0;
};

}  // namespace dtrt
