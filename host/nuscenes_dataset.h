// A dataset in the nuScenes layout (the devkit's conventions, docs/datasets.md):
//
//   ROOT/v1.0-<name>/{scene,sample,sample_data,calibrated_sensor,sensor,ego_pose}.json
//   ROOT/samples/CAM_*/<file>.jpg           (sample_data.filename is relative to ROOT)
//
// read with the project's JSON reader into per-sample frame sets: for every sample, the
// key-frame image of each camera the model's rig names (sample_data with is_key_frame and the
// sample's token, its channel from sensor.channel through calibrated_sensor.sensor_token)
// and that camera's calibration (camera_intrinsic; translation and rotation [w, x, y, z],
// camera → ego). Then load_nuscenes_frames decodes the JPEGs (host/jpeg.h), resizes and crops
// them as drivetok does a camera stream (plan_resize_crop, runtime/kernels/ref/preprocess.h)
// into the model input, and moves each K the same way (resize_crop_intrinsics) into the rig
// the tokenizer is initialised with.
//
// Errors name the file. A missing or malformed table fails the whole dataset
// (open_nuscenes); what is wrong with one sample — a camera without a key frame, a
// calibration whose rotation is not a unit quaternion — puts that sample on the `bad` list
// and the others go on; an image that is missing or not a JPEG is load_nuscenes_frames'
// error for that sample. Host code (allocates); a library API, so that a Python binding or a
// batch runner can call it as dt-tokenize-dataset does.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "runtime/core/status.h"
#include "runtime/geometry/rig.h"

namespace dtrt {

// |‖q‖ − 1| above this is "not a unit quaternion". The devkit writes rotations with
// 16 significant digits (norms within 1e-12 of 1); a rig file's looser 1e-3 warning is for
// hand-written rigs, a dataset's calibration is machine-written.
constexpr double kNuScenesQuaternionTolerance = 1e-6;

struct NuScenesCamera {  // one key-frame camera image of a sample
  std::string channel;   // sensor.channel, e.g. "CAM_FRONT" (= the rig camera's name)
  std::string sample_data_token, calibrated_sensor_token, ego_pose_token;
  std::string filename;          // sample_data.filename, relative to the root
  uint64_t timestamp_us = 0;     // sample_data.timestamp: capture time, microseconds
  uint32_t width = 0, height = 0;  // sample_data's image size, which camera_intrinsic refers to
  double K[9] = {0};             // camera_intrinsic, row-major
  double translation[3] = {0};   // camera → ego, metres
  double rotation[4] = {1, 0, 0, 0};  // camera → ego, unit quaternion [w, x, y, z]
  double ego_translation[3] = {0};    // ego_pose: ego → global at the capture time
  double ego_rotation[4] = {1, 0, 0, 0};
};

struct NuScenesSample {
  std::string token, scene_token, scene_name;
  uint64_t timestamp_us = 0;          // sample.timestamp
  std::vector<NuScenesCamera> cams;   // in the order of the channels given to open_nuscenes
};

struct NuScenesBadSample {
  std::string token;  // the sample token
  std::string error;  // what is wrong, naming the file
};

struct NuScenesIndex {
  std::string root;         // as given
  std::string version_dir;  // ROOT/v1.0-<name>
  std::vector<NuScenesSample> samples;  // usable samples: scene.json's order, then by timestamp
  std::vector<NuScenesBadSample> bad;   // skipped samples, in the same order
};

// The tables that must be there (docs/datasets.md).
extern const char* const kNuScenesTables[6];

// Reads the tables of ROOT/<version> (version "" : the one v1.0-* directory; several are an
// error asking for one) and indexes every sample for `channels` (the model rig's camera
// names, in its order). kIoError / kInvalidArgument naming the file for a missing or malformed
// table, a record without a field it needs, a token that is defined twice or a reference
// table entry that is missing; per-sample problems go to out->bad.
Status open_nuscenes(const std::string& root, const std::string& version, const std::vector<std::string>& channels,
                     NuScenesIndex* out);

// Camera names of a rig, in its order (the `channels` of open_nuscenes).
std::vector<std::string> rig_camera_names(const Rig& rig);

// One sample as the model's input: every camera's JPEG (ROOT/filename) decoded, checked to
// be the size sample_data states, resized and cropped into input [n_cams][3][model_h][model_w]
// (normalised as the tokenizer expects), and the rig at the model input (K moved by the same
// resize and crop; extrinsics as calibrated). `kernels` picks the preprocessing kernel set
// (null: the active one). Errors name the image file.
Status load_nuscenes_frames(const NuScenesIndex& index, const NuScenesSample& sample, uint32_t model_w,
                            uint32_t model_h, const char* kernels, float* input, Rig* rig);

}  // namespace dtrt
