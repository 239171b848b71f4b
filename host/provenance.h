// The parts of a token file's provenance (host/token_header.h TokenProvenance,
// docs/datasets.md) that every producer computes the same way: the model's hash and
// precision, the rig's hash, names and ids copied in safely. Host code.
#pragma once
#include <cstdint>
#include <string>

#include "host/token_header.h"
#include "runtime/core/model_file.h"
#include "runtime/geometry/rig.h"

namespace dtrt {

// SHA-256 of the whole model file (what `sha256sum MODEL.dtm` prints).
void model_file_sha256(const ModelFile& model, uint8_t out[32]);
// The precision of the weights as dt-quant --precision names it: int8 if any weight is I8,
// else bf16 if any is BF16, else fp32.
ModelPrecision model_precision(const ModelFile& model);
// SHA-256 of rig_to_json(rig): the rig the tokenizer was initialised with, in the canonical
// text of host/rig_file.h (shortest round-trip numbers), so equal rigs hash equal.
void rig_sha256(const Rig& rig, uint8_t out[32]);
// 64 hex digits.
std::string sha256_text(const uint8_t digest[32]);

// A sample id for the block: kInvalidArgument unless 1..63 printable ASCII characters.
Status set_sample_id(TokenProvenance* p, const std::string& id);
// n_cams and the camera names from the rig, a byte that is not printable ASCII as '?'
// (timestamps left as they are).
void set_provenance_cameras(TokenProvenance* p, const Rig& rig);

}  // namespace dtrt
