// One shard of a token dataset (docs/datasets.md "Token datasets"): N samples' scene tokens
// and their provenance in one safetensors file, readable by any safetensors or numpy reader:
//
//   tokens                [N, 32, 32, C]   F32, BF16 (round to nearest even) or I8
//   token_scale           [N]       F32    I8 only: value = stored · scale (per sample, absmax/127)
//   frame_id              [N]       I64
//   capture_timestamp_ns  [N]       I64    the oldest camera's
//   camera_timestamp_ns   [N, cams] I64    per camera, rig order (0: not in the set)
//   camera_valid          [N]       U8     bit c: camera c was in the set
//   frame_ok              [N]       U8     0: the tokens were not all finite (stored as zeros)
//   __metadata__: format "drivetok-token-shard 1", shard, dtype, source, clock, precision,
//                 model_sha256, cameras (JSON array), samples (JSON array of sample ids),
//                 scenes and rig_sha256 (JSON arrays, one per sample)
//
// Host code: allocates.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "host/dataset_tokenizer.h"
#include "runtime/core/tensor.h"

namespace dtrt {

constexpr const char* kTokenShardFormat = "drivetok-token-shard 1";

// "f32" / "bf16" / "int8" ↔ DType (F32, BF16, I8); false for anything else.
bool parse_shard_dtype(const std::string& name, DType* out);
const char* shard_dtype_name(DType t);

// The file's bytes for `samples` (all with the same channel count and cameras; scenes[i] is
// sample i's scene name). kInvalidArgument when they disagree or there are none.
Status encode_token_shard(const std::vector<SampleTokens>& samples, const std::vector<std::string>& scenes,
                          DType dtype, uint32_t shard_index, std::vector<uint8_t>* out);

// I8 storage of one sample: scale = max|v| / 127 (1 when all are zero), stored = round(v/scale).
void quantize_tokens_s8(const float* v, size_t n, int8_t* out, float* scale);

}  // namespace dtrt
