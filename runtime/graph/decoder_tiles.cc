#include "runtime/graph/decoder_tiles.h"

#include "runtime/core/arena.h"

namespace dtrt {

namespace {

// Group of an internal position: 0 = CLS, 1 + sig for a scene token with signature sig
// (< 256), 1 + 256 + c for a view token of camera c.
constexpr int32_t kViewGroup0 = 1 + 256;

// May a token of group a attend to a token of group b? (docs/model.md §6, symmetric.)
bool groups_allowed(int32_t a, int32_t b) {
  if (a == 0 || b == 0) return true;                         // CLS sees and is seen by all
  const bool sa = a < kViewGroup0, sb = b < kViewGroup0;
  if (sa == sb) return true;                                 // scene↔scene, view↔view
  const int32_t sig = (sa ? a : b) - 1, cam = (sa ? b : a) - kViewGroup0;
  return (sig >> cam & 1) != 0;                              // scene↔view: M[cam][s]
}

int32_t div_up(int32_t a, int32_t b) { return (a + b - 1) / b; }

uint32_t signature(const ModelConfig& c, const uint8_t* vis, int32_t s) {
  uint32_t sig = 0;
  for (uint32_t cam = 0; cam < c.n_cams; ++cam) sig |= (vis[cam * kSceneTokens + s] ? 1u : 0u) << cam;
  return sig;
}

}  // namespace

ref::MaskTiles DecoderTiles::mask_tiles() const {
  ref::MaskTiles t;
  t.nq = t.nk = n_tokens;
  t.n_qt = t.n_kt = n_tiles;
  t.q_start = t.k_start = start;
  t.summary = summary;
  return t;
}

int32_t decoder_tiles_capacity(const ModelConfig& c, int32_t tile) {
  const int32_t groups = 1 << (c.n_cams < kMaxCams ? c.n_cams : kMaxCams);  // signatures: ≤ 256
  const int32_t np = static_cast<int32_t>(cfg_np(c));
  // Σ_g ceil(size_g / tile) ≤ ceil(1024 / tile) + n_groups for the scene, one tile for CLS.
  return 1 + div_up(kSceneTokens, tile) + groups + static_cast<int32_t>(c.n_cams) * div_up(np, tile);
}

size_t decoder_tiles_bytes(const ModelConfig& c, int32_t tile) {
  const size_t cap = static_cast<size_t>(decoder_tiles_capacity(c, tile));
  return align_up((cap + 1) * sizeof(int32_t)) + align_up(cap * cap) + align_up(kSceneTokens * sizeof(int32_t)) +
         align_up(cap * sizeof(int32_t));
}

void build_decoder_tiles(const ModelConfig& c, const uint8_t* vis, int32_t tile, uint8_t* storage, DecoderTiles* t) {
  const int32_t cap = decoder_tiles_capacity(c, tile), np = static_cast<int32_t>(cfg_np(c));
  t->start = reinterpret_cast<int32_t*>(storage);
  t->summary = storage + align_up((static_cast<size_t>(cap) + 1) * sizeof(int32_t));
  t->scene_order = reinterpret_cast<int32_t*>(t->summary + align_up(static_cast<size_t>(cap) * cap));
  int32_t* group_of_tile = t->scene_order + kSceneTokens;  // [cap] (1024 int32 is 64-aligned)
  t->n_tokens = 1 + kSceneTokens + static_cast<int32_t>(c.n_cams) * np;

  // Scene tokens sorted by signature (a stable counting sort), raster order inside a group.
  int32_t count[256] = {0};
  for (int32_t s = 0; s < kSceneTokens; ++s) ++count[signature(c, vis, s)];
  int32_t first[256];
  int32_t pos = 0;
  t->n_groups = 0;
  for (int g = 0; g < 256; ++g) {
    first[g] = pos;
    pos += count[g];
    t->n_groups += count[g] > 0;
  }
  for (int32_t s = 0; s < kSceneTokens; ++s) t->scene_order[first[signature(c, vis, s)]++] = s;

  // Tile boundaries and the group of each tile. A group of n tokens becomes ceil(n/tile)
  // tiles of nearly equal size.
  int32_t n = 0, at = 0;
  t->max_tile = 0;
  auto add_group = [&](int32_t size, int32_t group) {
    const int32_t k = div_up(size, tile);
    for (int32_t i = 0; i < k; ++i) {
      const int32_t len = size / k + (i < size % k ? 1 : 0);
      t->start[n] = at;
      group_of_tile[n] = group;
      at += len;
      t->max_tile = len > t->max_tile ? len : t->max_tile;
      ++n;
    }
  };
  add_group(1, 0);
  for (int g = 0; g < 256; ++g)
    if (count[g] > 0) add_group(count[g], 1 + g);
  for (uint32_t cam = 0; cam < c.n_cams; ++cam) add_group(np, kViewGroup0 + static_cast<int32_t>(cam));
  t->start[n] = at;
  t->n_tiles = n;

  for (int k = 0; k < 3; ++k) t->tiles[k] = t->pairs[k] = 0;
  for (int32_t a = 0; a < n; ++a)
    for (int32_t b = 0; b < n; ++b) {
      const uint8_t s = groups_allowed(group_of_tile[a], group_of_tile[b]) ? ref::kTileAll : ref::kTileNone;
      t->summary[a * n + b] = s;
      ++t->tiles[s];
      t->pairs[s] += static_cast<int64_t>(t->start[a + 1] - t->start[a]) * (t->start[b + 1] - t->start[b]);
    }
}

void decoder_dense_mask(const ModelConfig& c, const uint8_t* vis, const int32_t* scene_order, uint8_t* mask) {
  const int32_t np = static_cast<int32_t>(cfg_np(c)), T = 1 + kSceneTokens + static_cast<int32_t>(c.n_cams) * np;
  // Group of every internal position, then the mask from the groups.
  for (int32_t a = 0; a < T; ++a) {
    int32_t ga;
    if (a == 0) ga = 0;
    else if (a <= kSceneTokens) ga = 1 + static_cast<int32_t>(signature(c, vis, scene_order[a - 1]));
    else ga = kViewGroup0 + (a - 1 - kSceneTokens) / np;
    for (int32_t b = 0; b < T; ++b) {
      int32_t gb;
      if (b == 0) gb = 0;
      else if (b <= kSceneTokens) gb = 1 + static_cast<int32_t>(signature(c, vis, scene_order[b - 1]));
      else gb = kViewGroup0 + (b - 1 - kSceneTokens) / np;
      mask[static_cast<size_t>(a) * T + b] = groups_allowed(ga, gb) ? 1 : 0;
    }
  }
}

}  // namespace dtrt
