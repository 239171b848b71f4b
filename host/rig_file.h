// Rig files: the camera rig as JSON (docs/model.md §3, docs/formats.md "Rig file (JSON)").
//   {"name": str, "about": str (optional, free text),
//    "cameras": [{"name": str, "image_size": [W, H], "K": [[fx,0,cx],[0,fy,cy],[0,0,1]],
//                 "translation": [x,y,z], "rotation": [w,x,y,z], "source": str (optional,
//                 default "synthetic")}, ...]}
// Host code (allocates); errors come back as Status kBadRig / kIoError naming the camera
// and the field, e.g. "bad rig: camera 2 (CAM_BACK): K must be 3x3 numbers".
#pragma once
#include <string>

#include "runtime/core/config.h"
#include "runtime/core/status.h"
#include "runtime/geometry/rig.h"

namespace dtrt {

// Parses and validates (validate_rig plus: known fields only, names non-empty, unique and
// short enough, image size integral). *out is written only on success. The quaternion is
// stored as written (consumers normalise it, docs/model.md §3).
Status parse_rig_json(const std::string& text, Rig* out);

// Reads `path` and parses it; messages are prefixed with the path.
Status load_rig_file(const std::string& path, Rig* out);

// kBadRig unless the rig has one camera per camera input of the model: every host buffer
// of frames is sized by the model's n_cams, and rendering or reading a rig's cameras into it
// must not run past it (a 7-camera rig for a 6-camera model overflowed dt-quant's
// calibration frames). Tools check this right after loading both.
Status check_rig_for_model(const Rig& rig, const ModelConfig& cfg);

// The rig as JSON text in the same format (numbers in shortest round-trip form, so
// parse_rig_json(rig_to_json(r)) reproduces r exactly).
std::string rig_to_json(const Rig& rig);

}  // namespace dtrt
