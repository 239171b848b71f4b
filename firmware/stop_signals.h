// drivetok's signal policy, installed before any device, file or ring is opened (so that
// a SIGINT during start-up still ends in the clean shutdown that releases them):
//   SIGINT / SIGTERM set a stop flag (no SA_RESTART: a poll() returns EINTR and the loop
//   sees the flag between frame sets or inside a wait);
//   SIGPIPE is ignored: a sink whose reader went away gets EPIPE from write(2), counted
//   as that sink's failure, instead of killing the process.
// The previous dispositions come back when the object goes.
#pragma once
#include <csignal>

namespace dtrt {

class StopSignals {
 public:
  StopSignals();
  ~StopSignals();
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
  // The flag frame sync polls; non-zero once SIGINT or SIGTERM arrived.
  static const volatile sig_atomic_t* flag();
  static int signal_seen();  // SIGINT / SIGTERM, or 0

 private:
  struct sigaction old_int_, old_term_, old_pipe_;
};

}  // namespace dtrt
