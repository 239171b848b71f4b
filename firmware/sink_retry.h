// What the frame loop does when a sink fails (docs/reliability_streams.md "Sinks"): the
// sinks are independent. A failed publish is counted and logged for that sink only;
// the other sinks get the frame set as usual. The failing sink is tried again with an
// exponential back-off in frame sets — 1, 2, 4, … at most kMaxSinkBackoff sets after its
// latest failure — so a full disk costs one failed write now and then rather than one
// every set; the first success resets it (logged as recovered).
// Plain state, no allocation: one per sink, made at start-up.
#pragma once
#include <cstdint>

#include "runtime/core/status.h"

namespace dtrt {

constexpr uint32_t kMaxSinkBackoff = 64;

class SinkRetry {
 public:
  // Whether frame set `set` should be offered to the sink (false: skipped while backing off).
  bool due(long set) const { return set >= retry_at_; }
  void succeeded() {
    ++published, consecutive = 0, retry_at_ = 0;
  }
  void failed(long set, const Status& why) {
    ++failures;
    ++consecutive;
    const uint32_t shift = consecutive - 1 < 6 ? consecutive - 1 : 6;
    const uint32_t wait = (1u << shift) < kMaxSinkBackoff ? (1u << shift) : kMaxSinkBackoff;
    retry_at_ = set + static_cast<long>(wait);
    last_error = why;
  }
  void skipped_one() { ++skipped; }

  uint64_t published = 0, failures = 0, skipped = 0;  // sets written, failed attempts, sets skipped backing off
  uint32_t consecutive = 0;                           // failures since the last success
  Status last_error;

 private:
  long retry_at_ = 0;
};

}  // namespace dtrt
