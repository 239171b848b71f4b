#include "host/host_runtime.h"

#include <unistd.h>

#include <chrono>
#include <cstring>
#include <new>

#include "host/safetensors.h"
#include "runtime/graph/decoder_weights.h"
#include "runtime/graph/weights.h"

namespace dtrt {

Status load_model(const std::string& path, HostModel* out) {
  DTRT_RETURN_IF_ERROR(read_file_aligned(path, &out->bytes));
  DTRT_RETURN_IF_ERROR(parse_model_file(out->bytes.data, out->bytes.size, &out->file));
  return verify_model_weights(out->file);
}

Status verify_model_weights(const ModelFile& model) {
  auto tok = std::make_unique<TokenizerWeights>();  // tables of pointers, too big for the stack
  DTRT_RETURN_IF_ERROR(bind_from_model(model, tok.get()));
  uint32_t decoder_tensors = 0;
  DTRT_RETURN_IF_ERROR(count_decoder_tensors(model, &decoder_tensors));
  if (decoder_tensors == 0) return Status::Ok();
  auto dec = std::make_unique<DecoderWeights>();
  return bind_decoder_from_model(model, dec.get());
}

Status model_from_tensors(const ModelConfig& cfg, const std::vector<ModelTensor>& tensors, HostModel* out) {
  std::vector<uint8_t> bytes;
  DTRT_RETURN_IF_ERROR(serialize_model(cfg, tensors, &bytes));
  AlignedBytes& al = out->bytes;
  al.storage.assign(bytes.size() + 64, 0);
  al.data = al.storage.data() + (64 - reinterpret_cast<uintptr_t>(al.storage.data()) % 64) % 64;
  al.size = bytes.size();
  std::memcpy(al.data, bytes.data(), bytes.size());
  return parse_model_file(al.data, al.size, &out->file);
}

// An arena larger than the machine's memory would be zero-filled into the OOM killer (or
// throw): a config whose output sizes are not tied to any weight (the occupancy grid, the
// input size) can ask for terabytes. A clear error instead.
Status check_arena_fits(size_t bytes, const ModelConfig& cfg) {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
  if (pages <= 0 || page <= 0) return Status::Ok();  // unknown: let the allocation answer
  const unsigned long long memory = static_cast<unsigned long long>(pages) * static_cast<unsigned long long>(page);
  if (bytes <= memory) return Status::Ok();
  return make_status(StatusCode::kInvalidArgument,
                     "the %s model's config needs an arena of %zu bytes, more than this machine's %llu bytes of "
                     "memory", cfg.preset, bytes, memory);
}

Status make_pipeline(const ModelFile& model, const Rig& rig, const PipelineOptions& opts, HostPipeline* out,
                     size_t arena_bytes) {
  DTRT_RETURN_IF_ERROR(verify_model_weights(model));  // the config is a verified fact before it sizes the arena
  DTRT_RETURN_IF_ERROR(out->pipe->plan(model.config, opts));
  const size_t bytes = arena_bytes ? arena_bytes : out->pipe->required_arena_bytes();
  DTRT_RETURN_IF_ERROR(check_arena_fits(bytes, model.config));
  try {
    out->arena.assign(bytes, 0);
  } catch (const std::bad_alloc&) {
    return make_status(StatusCode::kInvalidArgument, "cannot allocate an arena of %zu bytes for the %s model", bytes,
                       model.config.preset);
  }
  return out->pipe->init(model, rig, out->arena.data(), out->arena.size(), opts);
}

Status load_input_images(const std::string& path, const TensorView& input) {
  SafetensorsFile in;
  DTRT_RETURN_IF_ERROR(in.open(path));
  const SafeTensor* images = in.find("images");
  const std::vector<int64_t> want(input.shape, input.shape + input.ndim);
  if (images == nullptr || images->dtype != DType::kF32 || images->shape != want)
    return make_status(StatusCode::kShapeMismatch, "%s: inputs must hold f32 'images' [%lld, 3, %lld, %lld]",
                       path.c_str(), static_cast<long long>(want[0]), static_cast<long long>(want[2]),
                       static_cast<long long>(want[3]));
  std::memcpy(input.data, images->data, input.nbytes());
  return Status::Ok();
}

double now_seconds() {
  using namespace std::chrono;
  return duration<double>(steady_clock::now().time_since_epoch()).count();
}

}  // namespace dtrt
