// The table side of the nuScenes-layout reader: the six JSON tables, their token indexes,
// and every sample resolved to its key-frame camera images and calibrations. The image side
// (decode, resize, crop, rig) is host/nuscenes_frames.cc.
#include "host/nuscenes_dataset.h"

#include <dirent.h>
#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <unordered_map>

#include "host/json.h"
#include "host/regular_file.h"
#include "host/rig_file.h"

namespace dtrt {

const char* const kNuScenesTables[6] = {"scene", "sample", "sample_data", "calibrated_sensor", "sensor", "ego_pose"};

namespace {

// One table's or one sample's problem, with the file named; caught in open_nuscenes (a table:
// the dataset fails) or per sample (the sample goes on the bad list).
struct DataError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// A trainval sample_data.json is some hundreds of MB; a table beyond 4 GiB is not one.
constexpr uint64_t kMaxTableBytes = uint64_t{4} << 30;

struct Table {
  std::string name, path;
  JsonValue doc;
  std::unordered_map<std::string, size_t> by_token;

  const JsonValue& rec(size_t i) const { return doc.items[i]; }
  // The record of `token`, or a DataError saying who referred to it.
  const JsonValue& at(const std::string& token, const std::string& from) const {
    auto it = by_token.find(token);
    if (it == by_token.end()) throw DataError(path + ": no " + name + " with token '" + json_printable(token) +
                                              "' (referred to by " + from + ")");
    return doc.items[it->second];
  }
};

std::string token_of(const JsonValue& rec) { return rec.get("token")->text; }
std::string where(const Table& t, const JsonValue& rec) {
  return t.path + ": " + t.name + " " + json_printable(token_of(rec));
}

const JsonValue& field(const Table& t, const JsonValue& rec, const char* key, JsonValue::Type type) {
  const JsonValue* v = rec.get(key);
  if (!v || v->type != type)
    throw DataError(where(t, rec) + ": field '" + key + "' " + (v ? "is not a " : "is missing, want a ") +
                    json_type_name(type));
  return *v;
}
std::string text_field(const Table& t, const JsonValue& rec, const char* key) {
  return field(t, rec, key, JsonValue::Type::kString).text;
}
uint64_t uint_field(const Table& t, const JsonValue& rec, const char* key, uint64_t max) {
  uint64_t v = 0;
  if (!field(t, rec, key, JsonValue::Type::kNumber).as_uint64(&v) || v > max)
    throw DataError(where(t, rec) + ": field '" + key + "' must be an integer in [0, " + std::to_string(max) + "]");
  return v;
}
void numbers_field(const Table& t, const JsonValue& rec, const char* key, size_t n, double* out) {
  const JsonValue& a = field(t, rec, key, JsonValue::Type::kArray);
  if (a.items.size() != n) throw DataError(where(t, rec) + ": field '" + key + "' must hold " + std::to_string(n) + " numbers");
  for (size_t i = 0; i < n; ++i) {
    if (!a.items[i].is_number()) throw DataError(where(t, rec) + ": field '" + key + "' must hold numbers");
    out[i] = a.items[i].number;
  }
}
void intrinsic_field(const Table& t, const JsonValue& rec, double K[9]) {
  const JsonValue& a = field(t, rec, "camera_intrinsic", JsonValue::Type::kArray);
  bool ok = a.items.size() == 3;
  for (size_t r = 0; ok && r < 3; ++r) {
    ok = a.items[r].is_array() && a.items[r].items.size() == 3;
    for (size_t c = 0; ok && c < 3; ++c) {
      ok = a.items[r].items[c].is_number();
      K[r * 3 + c] = a.items[r].items[c].number;
    }
  }
  if (!ok) throw DataError(where(t, rec) + ": camera_intrinsic must be 3x3 numbers (a camera's calibration)");
}
// A rotation must be a rotation: no silent normalising of a calibration that is wrong.
void rotation_field(const Table& t, const JsonValue& rec, double q[4]) {
  numbers_field(t, rec, "rotation", 4, q);
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!(std::fabs(norm - 1.0) <= kNuScenesQuaternionTolerance))
    throw DataError(where(t, rec) + ": rotation is not a unit quaternion (norm " + json_number(norm) + ")");
}

Status load_table(const std::string& dir, const char* name, Table* t) {
  t->name = name;
  t->path = dir + "/" + name + ".json";
  std::string text, err;
  DTRT_RETURN_IF_ERROR(read_regular_file(t->path, &text, kMaxTableBytes, "nuScenes table"));
  if (!parse_json(text, &t->doc, &err))
    return make_status(StatusCode::kInvalidArgument, "%s: %s", t->path.c_str(), err.c_str());
  if (!t->doc.is_array())
    return make_status(StatusCode::kInvalidArgument, "%s: not a JSON array of records", t->path.c_str());
  for (size_t i = 0; i < t->doc.items.size(); ++i) {
    const JsonValue& r = t->doc.items[i];
    const JsonValue* tok = r.is_object() ? r.get("token") : nullptr;
    if (!tok || !tok->is_string() || tok->text.empty())
      return make_status(StatusCode::kInvalidArgument, "%s: record %zu has no string 'token'", t->path.c_str(), i);
    if (!t->by_token.emplace(tok->text, i).second)
      return make_status(StatusCode::kInvalidArgument, "%s: token '%s' is defined twice", t->path.c_str(),
                         json_printable(tok->text).c_str());
  }
  return Status::Ok();
}

bool is_dir(const std::string& p) {
  struct stat st;
  return ::stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

// ROOT/<version>, or the one ROOT/v1.0-* when version is "".
Status find_version_dir(const std::string& root, const std::string& version, std::string* out) {
  if (!version.empty()) {
    *out = root + "/" + version;
    if (!is_dir(*out)) return make_status(StatusCode::kIoError, "nuScenes dataset: no directory %s", out->c_str());
    return Status::Ok();
  }
  DIR* d = ::opendir(root.c_str());
  if (!d) return make_status(StatusCode::kIoError, "cannot read nuScenes root '%s': %s", root.c_str(), std::strerror(errno));
  std::vector<std::string> found;
  while (const dirent* e = ::readdir(d))
    if (std::strncmp(e->d_name, "v1.0-", 5) == 0 && is_dir(root + "/" + e->d_name)) found.push_back(e->d_name);
  ::closedir(d);
  if (found.size() != 1)
    return make_status(StatusCode::kInvalidArgument, "nuScenes root '%s': %zu v1.0-* table directories, %s",
                       root.c_str(), found.size(), found.empty() ? "want one" : "choose one (--version)");
  *out = root + "/" + found[0];
  return Status::Ok();
}

struct Tables {
  Table scene, sample, sample_data, calibrated_sensor, sensor, ego_pose;
  std::unordered_map<std::string, std::vector<size_t>> key_frames;  // sample token → its key-frame sample_data
};

Status load_tables(const std::string& dir, Tables* T) {
  Table* all[6] = {&T->scene, &T->sample, &T->sample_data, &T->calibrated_sensor, &T->sensor, &T->ego_pose};
  for (int i = 0; i < 6; ++i) DTRT_RETURN_IF_ERROR(load_table(dir, kNuScenesTables[i], all[i]));
  try {
    for (size_t i = 0; i < T->sample_data.doc.items.size(); ++i) {
      const JsonValue& sd = T->sample_data.rec(i);
      if (field(T->sample_data, sd, "is_key_frame", JsonValue::Type::kBool).boolean)
        T->key_frames[text_field(T->sample_data, sd, "sample_token")].push_back(i);
    }
  } catch (const DataError& e) {
    return make_status(StatusCode::kInvalidArgument, "%s", e.what());
  }
  return Status::Ok();
}

// A dataset's file names stay inside its root.
void check_relative(const Table& t, const JsonValue& rec, const std::string& name) {
  if (name.empty() || name[0] == '/' || name.find("..") != std::string::npos)
    throw DataError(where(t, rec) + ": filename '" + json_printable(name) + "' must be a path inside the root");
}

// The calibration as a pinhole camera at its image size: validate_rig's structure (K's last
// row, finite numbers) and the rig file's plausibility (a field of view in 1..170 degrees),
// so a K for another image size is caught here, naming the calibration, not after the resize.
void check_calibration(const Tables& T, const JsonValue& cs, const NuScenesCamera& c) {
  Rig r;
  std::memset(&r, 0, sizeof r);
  std::snprintf(r.name, sizeof r.name, "nuscenes");
  r.n_cams = 1;
  RigCamera& k = r.cams[0];
  std::snprintf(k.name, sizeof k.name, "%s", c.channel.c_str());
  k.width = c.width, k.height = c.height;
  std::memcpy(k.K, c.K, sizeof k.K);
  std::memcpy(k.translation, c.translation, sizeof k.translation);
  std::memcpy(k.rotation, c.rotation, sizeof k.rotation);
  Status s = validate_rig(r);
  if (s.ok()) s = check_rig_plausible(r, nullptr);
  if (!s.ok()) throw DataError(where(T.calibrated_sensor, cs) + ": " + s.message);
}

void fill_camera(const Tables& T, const JsonValue& sd, const JsonValue& cs, NuScenesCamera* c) {
  const Table& S = T.sample_data;
  c->sample_data_token = token_of(sd);
  c->calibrated_sensor_token = token_of(cs);
  c->filename = text_field(S, sd, "filename");
  check_relative(S, sd, c->filename);
  c->timestamp_us = uint_field(S, sd, "timestamp", UINT64_MAX / 1000);  // fits in ns
  c->width = static_cast<uint32_t>(uint_field(S, sd, "width", 65535));
  c->height = static_cast<uint32_t>(uint_field(S, sd, "height", 65535));
  intrinsic_field(T.calibrated_sensor, cs, c->K);
  numbers_field(T.calibrated_sensor, cs, "translation", 3, c->translation);
  rotation_field(T.calibrated_sensor, cs, c->rotation);
  check_calibration(T, cs, *c);
  c->ego_pose_token = text_field(S, sd, "ego_pose_token");
  const JsonValue& ep = T.ego_pose.at(c->ego_pose_token, "sample_data " + c->sample_data_token);
  numbers_field(T.ego_pose, ep, "translation", 3, c->ego_translation);
  numbers_field(T.ego_pose, ep, "rotation", 4, c->ego_rotation);
}

// The sample's key-frame image of every channel, in `channels` order (throws DataError).
NuScenesSample build_sample(const Tables& T, const JsonValue& rec, const std::vector<std::string>& channels) {
  NuScenesSample s;
  s.token = token_of(rec);
  s.timestamp_us = uint_field(T.sample, rec, "timestamp", UINT64_MAX / 1000);
  s.cams.resize(channels.size());
  auto kf = T.key_frames.find(s.token);
  for (size_t i : kf == T.key_frames.end() ? std::vector<size_t>() : kf->second) {
    const JsonValue& sd = T.sample_data.rec(i);
    const std::string from = "sample_data " + token_of(sd);
    const JsonValue& cs = T.calibrated_sensor.at(text_field(T.sample_data, sd, "calibrated_sensor_token"), from);
    const JsonValue& sn = T.sensor.at(text_field(T.calibrated_sensor, cs, "sensor_token"), "calibrated_sensor " + token_of(cs));
    const std::string ch = text_field(T.sensor, sn, "channel");
    const size_t c = std::find(channels.begin(), channels.end(), ch) - channels.begin();
    if (c == channels.size()) continue;  // LIDAR_TOP, RADAR_*, or a camera the model has not
    if (!s.cams[c].channel.empty())
      throw DataError(T.sample_data.path + ": sample " + s.token + " has two key-frame " + ch + " images (" +
                      s.cams[c].sample_data_token + ", " + token_of(sd) + ")");
    s.cams[c].channel = ch;
    fill_camera(T, sd, cs, &s.cams[c]);
  }
  for (size_t c = 0; c < channels.size(); ++c)
    if (s.cams[c].channel.empty())
      throw DataError(T.sample_data.path + ": sample " + s.token + " has no key-frame " + channels[c] + " image");
  return s;
}

// Samples grouped by scene (scene.json's order), by time within a scene.
std::vector<std::pair<size_t, size_t>> sample_order(const Tables& T, std::vector<NuScenesBadSample>* bad) {
  std::vector<std::pair<size_t, size_t>> order;  // (scene index, sample index)
  for (size_t i = 0; i < T.sample.doc.items.size(); ++i) {
    const JsonValue& r = T.sample.rec(i);
    const JsonValue* st = r.get("scene_token");
    auto it = st && st->is_string() ? T.scene.by_token.find(st->text) : T.scene.by_token.end();
    if (it == T.scene.by_token.end())
      bad->push_back({token_of(r), where(T.sample, r) + ": scene_token is missing or not in scene.json"});
    else
      order.push_back({it->second, i});
  }
  std::stable_sort(order.begin(), order.end(), [&](const auto& a, const auto& b) {
    if (a.first != b.first) return a.first < b.first;
    const JsonValue *ta = T.sample.rec(a.second).get("timestamp"), *tb = T.sample.rec(b.second).get("timestamp");
    return ta && tb && ta->is_number() && tb->is_number() && ta->number < tb->number;
  });
  return order;
}

}  // namespace

std::vector<std::string> rig_camera_names(const Rig& rig) {
  std::vector<std::string> names;
  for (uint32_t c = 0; c < rig.n_cams && c < kMaxCams; ++c) names.emplace_back(rig.cams[c].name);
  return names;
}

Status open_nuscenes(const std::string& root, const std::string& version, const std::vector<std::string>& channels,
                     NuScenesIndex* out) {
  if (!out || channels.empty() || channels.size() > kMaxCams)
    return make_status(StatusCode::kInvalidArgument, "open_nuscenes: want 1..%u camera channels", kMaxCams);
  try {
    NuScenesIndex idx;
    idx.root = root;
    DTRT_RETURN_IF_ERROR(find_version_dir(root, version, &idx.version_dir));
    Tables T;
    DTRT_RETURN_IF_ERROR(load_tables(idx.version_dir, &T));
    for (const auto& [scene, i] : sample_order(T, &idx.bad)) {
      const JsonValue& rec = T.sample.rec(i);
      try {
        NuScenesSample s = build_sample(T, rec, channels);
        s.scene_token = token_of(T.scene.rec(scene));
        const JsonValue* name = T.scene.rec(scene).get("name");
        s.scene_name = name && name->is_string() ? name->text : "";
        idx.samples.push_back(std::move(s));
      } catch (const DataError& e) {
        idx.bad.push_back({token_of(rec), e.what()});
      }
    }
    *out = std::move(idx);
    return Status::Ok();
  } catch (const std::exception& e) {  // bad_alloc on a huge table
    return make_status(StatusCode::kIoError, "nuScenes dataset '%s': %s", root.c_str(), e.what());
  }
}

}  // namespace dtrt
