// One Pipeline whose rig may change between runs (a dataset's scenes, a caller's frames):
// the first rig plans and allocates the arena, a different one re-initialises the Pipeline
// in the same arena, and the same rig again (equal SHA-256 of host/provenance's rig_sha256)
// does nothing. Used by DatasetTokenizer and FrameTokenizer. Host code: allocates.
#pragma once
#include <cstdint>

#include "host/host_runtime.h"

namespace dtrt {

class RigPipeline {
 public:
  Status use(const ModelFile& model, const Rig& rig, const PipelineOptions& opts);
  void forget() { have_rig_ = false; }   // the next use() re-initialises whatever the rig
  HostPipeline& host() { return hp_; }
  Pipeline* pipe() { return hp_.pipe.get(); }
  const uint8_t* rig_sha256() const { return rig_hash_; }  // of the rig in use
  int inits() const { return inits_; }                     // Pipeline inits so far

 private:
  HostPipeline hp_;
  uint8_t rig_hash_[32] = {};
  bool have_rig_ = false;
  int inits_ = 0;
};

}  // namespace dtrt
