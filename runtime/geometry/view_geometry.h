// Decoder geometry, computed once at init from the rig (docs/model.md §6). Float64 with
// Eigen's fixed-size matrices, stored as float32 / uint8 in the arena:
//   Plücker rays of every view-token patch centre (ego frame), and the token visibility
//   mask M[camera][scene token] over 8 height slices.
#pragma once
#include <cstdint>

#include "runtime/core/config.h"
#include "runtime/geometry/rig.h"

namespace dtrt {

constexpr uint32_t kVisSlices = 8;  // height slices of the decoder's visibility test

// Height of visibility slice k in metres: pc2 + (k + 0.5)/8 · (pc5 − pc2).
double vis_slice_z(const ModelConfig& cfg, uint32_t k);

// rays [n_cams][Np][6] = (d̂x, d̂y, d̂z, mx, my, mz): the unit direction (ego frame) of the ray
// from camera c's centre through the centre of patch p = py·Wp + px, pixel
// (16·px + 8, 16·py + 8) of the model input, and its moment m = t_c × d̂ (metres).
void compute_plucker_rays(const ModelConfig& cfg, const Rig& rig, float* rays);

// cells [n_cams][bev_h·bev_w]: 1 when the centre of BEV cell n = h·bev_w + w, at some of
// the 8 height slices, projects in front of camera c and strictly inside its image (§3's test).
void compute_cell_visibility(const ModelConfig& cfg, const Rig& rig, uint8_t* cells);

// vis [n_cams][1024]: the OR of compute_cell_visibility over the p×p cells of scene token
// s = i·32 + j (docs/model.md §6: the decoder's mask M).
void compute_token_visibility(const ModelConfig& cfg, const Rig& rig, uint8_t* vis);

}  // namespace dtrt
