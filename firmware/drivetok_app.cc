// drivetok_main: parse, set up, run, report (firmware/drivetok_args.h, drivetok_setup.h,
// drivetok_loop.h, drivetok_report.h).
#include "firmware/drivetok_app.h"

#include <cstdio>

#include "firmware/drivetok_args.h"
#include "firmware/drivetok_loop.h"
#include "firmware/drivetok_report.h"
#include "firmware/drivetok_setup.h"
#include "firmware/stop_signals.h"
#include "host/cli.h"
#include "host/json.h"

namespace dtrt {

namespace {

// A sink that failed now and then is a counted fault (exit 0); one that never published
// a single set of a run that tokenised some is a failed run (exit 1).
bool some_sink_never_published(const Drivetok& d, const LoopCounts& c) {
  bool never = false;
  for (size_t i = 0; i < d.sinks.size(); ++i)
    if (c.tokenised > 0 && d.sink_retry[i].published == 0) {
      char desc[160];
      d.sinks[i]->describe(desc, sizeof desc);
      std::fprintf(stderr, "drivetok: sink %s published nothing in %ld tokenised frame set(s): %s\n", desc, c.tokenised,
                   d.sink_retry[i].last_error.message);
      never = true;
    }
  return never;
}

}  // namespace

int drivetok_main(int argc, char** argv, const DrivetokHooks* hooks) {
  DrivetokArgs a;
  if (const int rc = parse_drivetok_args(argc, argv, &a); rc != kCliContinue) return rc;
  const StopSignals signals;  // before anything is opened: a SIGINT in start-up still shuts down cleanly
  Drivetok d;
  const Status s = set_up_drivetok(a, hooks, &d);
  if (!s.ok()) {
    std::fprintf(stderr, "drivetok: %s\n", json_printable(s.message, sizeof s.message).c_str());  // names may hold control bytes
    return kExitError;
  }
  LoopCounts counts;
  run_frame_loop(a, hooks, &d, &counts);
  d.stop_all();
  print_drivetok_report(a, d, counts);
  if (counts.rc) return counts.rc;
  if (some_sink_never_published(d, counts)) return kExitError;
  if (counts.tokenised > 0 && counts.nonfinite == counts.tokenised) {
    std::fprintf(stderr, "drivetok: every tokenised frame set (%ld) had non-finite scene tokens: the model or its "
                 "input is broken\n", counts.tokenised);
    return kExitError;
  }
  return counts.tokenised == 0 && counts.sets > 0 && !counts.signal ? 3 : kExitOk;
}

}  // namespace dtrt
