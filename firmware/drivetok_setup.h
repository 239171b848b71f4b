// drivetok's start-up: everything the frame loop runs on is made here, before the first
// frame set, and nothing after (firmware/drivetok_loop.h allocates nothing).
//   model + rig → one CameraChain per rig camera (sources opened, plans made, K moved to
//   the model input) → the Pipeline on the rig as the model sees it, with its thread pool
//   → the sinks → every source streaming and the frame sync.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "firmware/camera_chain.h"
#include "firmware/drivetok_app.h"
#include "firmware/drivetok_args.h"
#include "firmware/frame_sync.h"
#include "firmware/sink_retry.h"
#include "firmware/token_sink.h"
#include "host/host_runtime.h"
#include "host/provenance.h"
#include "host/thread_pool.h"
#include "host/token_file.h"

namespace dtrt {

struct Drivetok {
  HostModel model;
  Rig rig;        // as the rig file says (each camera's K for its own image size)
  Rig model_rig;  // as the model sees it: K moved to the model input of each stream
  std::vector<CameraChain> cams;
  std::vector<std::string> labels;  // each camera's name with control bytes escaped, for every log line
  std::unique_ptr<ThreadPool> pool;  // made once; the runtime only calls parallel_for
  HostPipeline pipe;
  double init_s = 0;
  std::vector<std::unique_ptr<TokenSink>> sinks;
  std::vector<SinkRetry> sink_retry;  // one per sink: failures, back-off (firmware/sink_retry.h)
  FileSink* file_sink = nullptr;  // one of `sinks`, or null
  TokenFileHeader proto;          // the token header every frame set starts from
  TokenProvenance prov;           // and its provenance: model and rig hashes, camera names (docs/formats.md)
  FrameSync sync;

  uint32_t n_cams() const { return rig.n_cams; }
  const char* label(uint32_t c) const { return labels[c].c_str(); }
  const ModelConfig& cfg() const { return model.file.config; }
  void stop_all();  // every source stopped, every sink closed; idempotent
  ~Drivetok() { stop_all(); }
};

// "camera 2 (CAM_FRONT_LEFT): <message without its code prefix>", same code.
Status for_camera(const Status& s, uint32_t c, const char* name);

// Loads, opens and starts everything; prints what it made. On failure the message names
// the input (and the camera) that failed.
Status set_up_drivetok(const DrivetokArgs& a, const DrivetokHooks* hooks, Drivetok* d);

}  // namespace dtrt
