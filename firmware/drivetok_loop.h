// drivetok's frame loop: per frame set, collect one frame per camera (frame sync),
// preprocess each into the model input, run the Pipeline with the cameras that
// delivered (camera_valid), publish the scene tokens to every sink, log. Nothing here
// allocates; SIGINT / SIGTERM stop it between sets (or inside a wait): the caller holds a
// StopSignals (firmware/stop_signals.h) for the whole run, set-up included.
#pragma once
#include <csignal>
#include <vector>

#include "firmware/drivetok_setup.h"

namespace dtrt {

struct LoopCounts {
  long sets = 0, tokenised = 0, partial = 0, empty = 0;
  long nonfinite = 0;  // tokenised sets whose scene tokens were not all finite: published with frame_ok = 0
  std::vector<double> run_s = std::vector<double>(4096);  // the last 4096 Pipeline::run times, seconds
  long n_runs = 0;
  int signal = 0;  // SIGINT / SIGTERM when one stopped the loop
  int rc = 0;      // non-zero: the exit status of a failure inside the loop
};

// Runs until a.frames sets (0: until stopped or every stream ended). The hooks' started /
// finished bracket the part that must not touch the heap.
void run_frame_loop(const DrivetokArgs& a, const DrivetokHooks* hooks, Drivetok* d, LoopCounts* c);

}  // namespace dtrt
