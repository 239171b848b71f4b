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

namespace {

// Index of the first element whose exponent bits are all ones (NaN or Inf), or -1.
int64_t first_non_finite(const uint8_t* p, uint64_t nbytes, DType dt) {
  if (dt == DType::kF32) {
    for (uint64_t i = 0; i + 4 <= nbytes; i += 4) {
      uint32_t v;
      std::memcpy(&v, p + i, 4);
      if ((v & 0x7f800000u) == 0x7f800000u) return static_cast<int64_t>(i / 4);
    }
  } else if (dt == DType::kBF16 || dt == DType::kF16) {
    const uint16_t mask = dt == DType::kBF16 ? 0x7f80u : 0x7c00u;
    for (uint64_t i = 0; i + 2 <= nbytes; i += 2) {
      uint16_t v;
      std::memcpy(&v, p + i, 2);
      if ((v & mask) == mask) return static_cast<int64_t>(i / 2);
    }
  }
  return -1;
}

}  // namespace

Status check_finite_weights(const ModelFile& model, const std::string& what) {
  for (uint32_t i = 0; i < model.n_tensors; ++i) {
    const DtmTensor& t = model.table[i];
    const DType dt = static_cast<DType>(t.dtype);
    int64_t at = first_non_finite(static_cast<const uint8_t*>(model.payload(t)), t.nbytes, dt);
    const bool weight = at >= 0;
    if (!weight && t.n_scales)
      at = first_non_finite(reinterpret_cast<const uint8_t*>(model.scales(t)), uint64_t{t.n_scales} * 4, DType::kF32);
    if (at >= 0)
      return make_status(StatusCode::kBadModelFile, "model file %s: tensor '%s' holds NaN or Inf (%s element %lld)",
                         what.c_str(), t.name, weight ? "weight" : "scale", static_cast<long long>(at));
  }
  return Status::Ok();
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

Status check_camera_valid(uint32_t camera_valid, const ModelConfig& cfg) {
  if (cfg.n_cams >= 32 || camera_valid >> cfg.n_cams == 0) return Status::Ok();
  return make_status(StatusCode::kInvalidArgument, "camera_valid 0x%x has bits above camera %u (the %s model has %u cameras)",
                     camera_valid, cfg.n_cams - 1, cfg.preset, cfg.n_cams);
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
