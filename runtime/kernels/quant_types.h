// The quantised formats every backend shares (docs/quantization.md), declared once:
// plain structs checked at compile time and ONE table of weight-format traits, as ggml does.
//
//   f32  : weights [out][in] fp32; activations fp32.
//   bf16 : weights [out][in] bf16 (the top 16 bits of an fp32, round-to-nearest-even);
//          the Linear's input is rounded to bf16 too; products accumulate in fp32.
//   int8 : weights [out][in] int8, symmetric per output channel: w ≈ q · w_scale[out],
//          q ∈ [-127, 127]; the input is int8 per tensor: x ≈ q · in_scale, q ∈ [-127, 127]
//          (round half to even); Σ q_x·q_w in int32; y = fma(float(acc), in_scale·w_scale, bias).
//
// Fast kernels pack the Linear's INPUT (never the weights: those stay row-major, exactly
// as the model file stores them, so the file is read zero-copy) into panels of kPanelM rows:
//   f32  panel: [K][kPanelM] floats              (one 16-lane vector per k)
//   bf16 panel: [K/2][kPanelM][2] bf16 pairs     (vdpbf16ps / bfdot order)
//   int8 panel: [K/4][kPanelM][4] int8 quads     (vpdpbusd / sdot order)
// and broadcast 1, 2 or 4 consecutive weights of one output row. K is padded with zeros
// to the group size inside a panel; rows past M are zero.
#pragma once
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "runtime/core/tensor.h"

namespace dtrt {

constexpr int kPanelM = 16;

// One record per quantised Linear, in the model tensor "quant.records" (U8 [n · 128]):
// what the runtime needs to quantise the layer's input, and what calibration saw.
struct QuantRecord {
  char weight[96];      // the weight tensor's name, NUL-terminated ("...attn.qkv.weight")
  float in_scale;       // int8 input scale (x ≈ q · in_scale); 0 for bf16 / f32 layers
  float in_absmax;      // largest |x| calibration saw at the input
  uint32_t method;      // CalibMethod that chose in_scale
  uint32_t calib_frames;
  uint32_t reserved[4]; // zero
};
static_assert(sizeof(QuantRecord) == 128, "QuantRecord is part of the .dtm format");
static_assert(offsetof(QuantRecord, in_scale) == 96, "QuantRecord layout");

enum class CalibMethod : uint32_t { kMinMax = 0, kPercentile = 1, kMse = 2 };

constexpr const char* kQuantRecordsTensor = "quant.records";

// Group of K a packed panel interleaves per lane, per weight format.
struct WeightFormat {
  DType dtype;
  const char* name;        // "f32", "bf16", "int8"
  uint32_t weight_bytes;   // per element
  uint32_t k_group;        // consecutive k per packed lane (1, 2, 4)
  uint32_t act_bytes;      // packed input bytes per element
  bool per_channel_scale;  // weights carry one fp32 scale per output row
};
// The one table (f32, bf16, int8); nullptr for a dtype that is not a weight format.
const WeightFormat* weight_format(DType t);

// --- Scalar conversions (the reference semantics of every fast path) -------------------

static inline uint16_t f32_to_bf16(float f) {  // round to nearest even; NaN stays NaN
  uint32_t u;
  std::memcpy(&u, &f, 4);
  if ((u & 0x7fffffffu) > 0x7f800000u) return static_cast<uint16_t>((u >> 16) | 0x40u);
  u += 0x7fffu + ((u >> 16) & 1u);
  return static_cast<uint16_t>(u >> 16);
}
static inline float bf16_to_f32(uint16_t b) {
  const uint32_t u = static_cast<uint32_t>(b) << 16;
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}
// q = clamp(round_half_even(x · inv_scale), -127, 127). The clamp comes first (in float)
// so huge values and infinities cannot overflow the conversion; NaN becomes 0.
static inline int8_t quantize_s8(float x, float inv_scale) {
  float v = x * inv_scale;
  v = v > 127.0f ? 127.0f : v;
  v = v < -127.0f ? -127.0f : v;
  if (!(v == v)) v = 0.0f;
  return static_cast<int8_t>(std::nearbyint(v));
}

}  // namespace dtrt
