#include "firmware/stop_signals.h"

#include <cstdio>
#include <cstring>

namespace dtrt {

namespace {

volatile sig_atomic_t g_stop = 0;
volatile sig_atomic_t g_signal = 0;

void on_signal(int sig) {
  g_stop = 1;
  g_signal = sig;
}

}  // namespace

StopSignals::StopSignals() {
  g_stop = 0, g_signal = 0;
  struct sigaction sa;
  std::memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, &old_int_);
  sigaction(SIGTERM, &sa, &old_term_);
  sa.sa_handler = SIG_IGN;
  sigaction(SIGPIPE, &sa, &old_pipe_);
}

StopSignals::~StopSignals() {
  // Whatever the log still buffers goes out while SIGPIPE is ignored: a closed stdout
  // then loses the text, not the exit status.
  std::fflush(stdout);
  std::fflush(stderr);
  sigaction(SIGINT, &old_int_, nullptr);
  sigaction(SIGTERM, &old_term_, nullptr);
  sigaction(SIGPIPE, &old_pipe_, nullptr);
}

const volatile sig_atomic_t* StopSignals::flag() { return &g_stop; }
int StopSignals::signal_seen() { return g_signal; }

}  // namespace dtrt
