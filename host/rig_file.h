// Rig files: the camera rig as JSON (docs/model.md §3, docs/formats.md "Rig file (JSON)").
//   {"name": str, "about": str (optional, free text),
//    "cameras": [{"name": str, "image_size": [W, H], "K": [[fx,0,cx],[0,fy,cy],[0,0,1]],
//                 "translation": [x,y,z], "rotation": [w,x,y,z], "source": str (optional,
//                 default "synthetic")}, ...]}
// Host code (allocates); errors come back as Status kBadRig / kIoError naming the camera
// and the field, e.g. "bad rig: camera 2 (CAM_BACK): K must be 3x3 numbers".
//
// Plausibility at load (docs/reliability_streams.md "Rig checks"): errors for what cannot
// be a pinhole camera — a focal length giving a field of view outside 1°..170° on its
// image axis; warnings (returned, printed by drivetok) for what a user may mean — a
// principal point outside the image, a rotation quaternion whose norm is off 1 by more
// than kRigQuaternionTolerance (it is normalised before use, so the rotation matrix is
// orthonormal to rounding either way; a far-off norm usually means a typo).
#pragma once
#include <string>
#include <vector>

#include "runtime/core/config.h"
#include "runtime/core/status.h"
#include "runtime/geometry/rig.h"

namespace dtrt {

// Parses and validates (validate_rig plus: known fields only, names non-empty, unique and
// short enough, image size integral). *out is written only on success. The quaternion is
// stored as written (consumers normalise it, docs/model.md §3).
// `warnings`, when given, receives one line per plausibility warning.
Status parse_rig_json(const std::string& text, Rig* out, std::vector<std::string>* warnings = nullptr);

// Reads `path` and parses it; messages are prefixed with the path.
Status load_rig_file(const std::string& path, Rig* out, std::vector<std::string>* warnings = nullptr);

constexpr double kRigQuaternionTolerance = 1e-3;  // | |q| - 1 | above this: a warning

// The plausibility checks above on a parsed rig (parse_rig_json runs them).
Status check_rig_plausible(const Rig& rig, std::vector<std::string>* warnings);

// Every camera sees at least one BEV cell of the model's range (at some of the decoder's
// height slices): kBadRig naming the first camera that sees none (pointing at the sky,
// or translated out of the grid).
Status check_rig_sees_bev(const ModelConfig& cfg, const Rig& rig);

// A camera name usable as a file name (drivetok --record DIR writes DIR/<name>.dtraw):
// 1..31 bytes of letters, digits, '.', '_', '-', not starting with '.'.
bool is_safe_file_name(const char* name);

// A name with every control or non-ASCII byte escaped as \xNN, for logs.
std::string printable_name(const char* name);

// kBadRig unless the rig has one camera per camera input of the model: every host buffer
// of frames is sized by the model's n_cams, and rendering or reading a rig's cameras into it
// must not run past it (a 7-camera rig for a 6-camera model overflowed dt-quant's
// calibration frames). Tools check this right after loading both.
Status check_rig_for_model(const Rig& rig, const ModelConfig& cfg);

// The rig as JSON text in the same format (numbers in shortest round-trip form, so
// parse_rig_json(rig_to_json(r)) reproduces r exactly).
std::string rig_to_json(const Rig& rig);

}  // namespace dtrt
