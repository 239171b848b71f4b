// Rig geometry, computed once at init (docs/model.md §3). Float64 throughout with
// Eigen's fixed-size matrices; results stored as float32 in the arena.
#pragma once
#include <cstdint>

#include "runtime/core/config.h"
#include "runtime/geometry/rig.h"

namespace dtrt {

// K (row-major 3×3, pixels) of the same camera once its src_w × src_h image is resized to
// dst_w × dst_h: the first row (fx, skew, cx) times dst_w/src_w, the second (fy, cy) times
// dst_h/src_h. The one place K follows an image resize: the tokenizer's and the decoder's
// K' (rig image → model input) and drivetok's (rig image → the stream a camera delivers).
void scale_intrinsics(const double K[9], uint32_t src_w, uint32_t src_h, uint32_t dst_w, uint32_t dst_h, double out[9]);

// lidar2img (ego → pixel, 4×4 row-major) of camera `cam`, with K resized from the rig's
// image size to the model input size (scale_intrinsics).
void camera_lidar2img(const RigCamera& cam, uint32_t img_w, uint32_t img_h, double out[16]);

// BEV cell centre in metres (docs/model.md §3).
void bev_cell_centre(const ModelConfig& cfg, uint32_t h, uint32_t w, double* x, double* y);
// Height of pillar anchor k in metres: BEVFormer's linspace(0.5, H − 0.5, Z)/H over the z
// range of height H metres (docs/model.md §3).
double z_anchor(const ModelConfig& cfg, uint32_t k);

// Projects every cell's anchors into every camera:
//   ref   [n_cams][N][Z][2]  (u/img_w, v/img_h), float32, also for invisible anchors;
//   vis   [n_cams][N]        1 if any anchor of the cell is visible in the camera;
//   count [N]                number of cameras that see the cell.
void compute_reference_points(const ModelConfig& cfg, const Rig& rig, float* ref, uint8_t* vis, uint8_t* count);

// Sinusoidal Fourier features of each cell centre, [N][4·pos_freqs] (float64 → float32).
void bev_fourier_features(const ModelConfig& cfg, float* out);

}  // namespace dtrt
