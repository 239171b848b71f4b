// The decoder's attention schedule, fixed at init from the token visibility mask M
// (docs/model.md §6, docs/decoder.md). Attention is permutation-equivariant, so the
// decoder keeps its sequence in an internal order chosen to make every tile clean:
//
//   [CLS | scene tokens grouped by visibility signature | view tokens camera by camera]
//
// where the signature of scene token s is Σ_c M[c][s]·2^c (groups in ascending signature,
// raster order inside a group). Tile boundaries (the same for queries and keys) are cut at
// every group boundary and every `tile` tokens inside a group (evenly), so each tile holds
// tokens of one group, and since the mask depends only on the groups of the two tokens,
// every (query tile, key tile) pair is either fully allowed or fully masked, for any rig:
// the kernel never reads a mask element, and fully masked tiles cost nothing.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/core/config.h"
#include "runtime/kernels/ref/masked_attention.h"

namespace dtrt {

constexpr int32_t kSceneTokens = static_cast<int32_t>(kTokGrid * kTokGrid);  // 1024

struct DecoderTiles {
  int32_t n_tokens = 0;  // T = 1 + 1024 + n_cams·Np
  int32_t n_tiles = 0;   // same boundaries for queries and keys
  int32_t max_tile = 0;  // largest tile (tokens)
  int32_t n_groups = 0;  // scene signature groups
  int32_t* start = nullptr;        // [n_tiles + 1] tile boundaries in the internal order
  uint8_t* summary = nullptr;      // [n_tiles][n_tiles] ref::kTileNone / kTileAll / kTileMixed
  int32_t* scene_order = nullptr;  // [1024] internal scene position k → scene token s (raster)
  int64_t tiles[3] = {0, 0, 0};    // tile pairs that are none / all / mixed
  int64_t pairs[3] = {0, 0, 0};    // token pairs in those tile pairs

  // The kernel's view of the schedule (queries and keys share the boundaries).
  ref::MaskTiles mask_tiles() const;
};

// Upper bound on n_tiles for any rig (sizes the persistent storage at plan time).
int32_t decoder_tiles_capacity(const ModelConfig& cfg, int32_t tile);
// Bytes of storage build_decoder_tiles needs (start, summary, scene_order), 64-aligned parts.
size_t decoder_tiles_bytes(const ModelConfig& cfg, int32_t tile);

// Fills `out` from the token visibility mask vis [n_cams][1024], using `storage`
// (decoder_tiles_bytes(cfg, tile) bytes, 64-byte aligned) for its arrays.
void build_decoder_tiles(const ModelConfig& cfg, const uint8_t* vis, int32_t tile, uint8_t* storage,
                         DecoderTiles* out);

// The full mask of the internal order, [T][T] uint8 (1 = may attend), for tests and the
// benchmark (the decoder itself never materialises it: T² bytes is 27.5 MB at `ecu`).
void decoder_dense_mask(const ModelConfig& cfg, const uint8_t* vis, const int32_t* scene_order, uint8_t* mask);

}  // namespace dtrt
