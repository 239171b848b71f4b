#include "host/rig_pipeline.h"

#include <cstring>

#include "host/provenance.h"

namespace dtrt {

Status RigPipeline::use(const ModelFile& model, const Rig& rig, const PipelineOptions& opts) {
  uint8_t h[32];
  dtrt::rig_sha256(rig, h);
  if (have_rig_ && std::memcmp(h, rig_hash_, 32) == 0) return Status::Ok();
  have_rig_ = false;  // until the init below succeeds
  if (!hp_.arena.empty()) DTRT_RETURN_IF_ERROR(hp_.pipe->init(model, rig, hp_.arena.data(), hp_.arena.size(), opts));
  else DTRT_RETURN_IF_ERROR(make_pipeline(model, rig, opts, &hp_));
  std::memcpy(rig_hash_, h, 32);
  have_rig_ = true;
  ++inits_;
  return Status::Ok();
}

}  // namespace dtrt
