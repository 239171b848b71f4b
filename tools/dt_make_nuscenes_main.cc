// dt-make-nuscenes: writes a small dataset in the nuScenes layout (docs/datasets.md) from
// the synthetic world, so the dataset reader is tested on exactly the layout it reads and
// nothing is downloaded:
//   OUT/v1.0-<version>/{scene,sample,sample_data,calibrated_sensor,sensor,ego_pose,log}.json
//   OUT/samples/CAM_*/<log>__<CHANNEL>__<timestamp>.jpg
// Scene i is synthetic drive SEED+i; its sample k is frame k (0.5 s apart). Tokens are
// 32 hex digits derived from the seed (splitmix64), timestamps microseconds, one
// calibrated_sensor per (scene, camera) as nuScenes has per log. A LIDAR_TOP key frame and a
// non-key-frame sweep per camera are listed too (their files are not written: the reader must
// skip both).
//   dt-make-nuscenes -o OUT [--rig R] [--seed S] [--scenes N] [--samples M] [--size WxH]
//                    [--quality Q] [--version NAME] [--threads T]
#include <sys/stat.h>

#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "host/cli.h"
#include "host/jpeg.h"
#include "host/json.h"
#include "host/output_file.h"
#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "runtime/geometry/geometry.h"

using namespace dtrt;

namespace {

constexpr uint64_t kEpochUs = 1533151603512404ull;  // a nuScenes-like capture date (2018)
constexpr uint64_t kSampleStepUs = 500000;          // synthetic frames are 0.5 s apart
constexpr uint64_t kCameraStaggerUs = 8333;         // cameras fire one after another, as nuScenes' do

uint64_t splitmix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

struct Params {
  std::string out, version = "v1.0-synth";
  uint64_t seed = 1;
  uint32_t scenes = 2, samples = 3, width = 400, height = 225;
  int quality = 90, threads = 2;
};

// Random-looking, stable tokens: kind (a table), a, b (indices) → 32 hex digits.
struct Tokens {
  uint64_t seed;
  std::string operator()(uint64_t kind, uint64_t a = 0, uint64_t b = 0) const {
    const uint64_t h1 = splitmix(seed ^ splitmix(kind * 1000003 + a) ^ splitmix(b + 0x51ED));
    const uint64_t h2 = splitmix(h1 ^ 0xA5A5A5A5ull);
    char s[33];
    std::snprintf(s, sizeof s, "%016llx%016llx", static_cast<unsigned long long>(h1), static_cast<unsigned long long>(h2));
    return s;
  }
};
enum Kind : uint64_t { kScene = 1, kSample, kSampleData, kSweep, kCalib, kSensor, kEgo, kLog, kLidar };

struct Layout {  // what every table needs to agree on
  Params p;
  Rig rig;
  Tokens tok;
  uint64_t sample_us(uint32_t scene, uint32_t k) const { return kEpochUs + (scene * 100ull + k) * kSampleStepUs; }
  uint64_t camera_us(uint32_t scene, uint32_t k, uint32_t c) const { return sample_us(scene, k) + c * kCameraStaggerUs; }
  std::string log_name(uint32_t scene) const {
    char s[64];
    std::snprintf(s, sizeof s, "n000-synth-seed%llu-scene%u", static_cast<unsigned long long>(p.seed + scene), scene);
    return s;
  }
  std::string image_name(uint32_t scene, uint32_t k, uint32_t c) const {
    const std::string ch = rig.cams[c].name;
    return "samples/" + ch + "/" + log_name(scene) + "__" + ch + "__" + std::to_string(camera_us(scene, k, c)) + ".jpg";
  }
};

JsonWriter& vec(JsonWriter& j, const char* key, const double* v, int n) {
  j.key(key).begin_array();
  for (int i = 0; i < n; ++i) j.value(v[i]);
  return j.end_array();
}
JsonWriter& prev_next(JsonWriter& j, const std::string& prev, const std::string& next) {
  return j.field("prev", prev).field("next", next);
}

std::string scene_table(const Layout& L) {
  JsonWriter j;
  j.begin_array();
  for (uint32_t s = 0; s < L.p.scenes; ++s) {
    char name[32];
    std::snprintf(name, sizeof name, "scene-%04u", s + 1);
    j.begin_object().field("token", L.tok(kScene, s)).field("log_token", L.tok(kLog, s));
    j.field("nbr_samples", L.p.samples).field("first_sample_token", L.tok(kSample, s, 0));
    j.field("last_sample_token", L.tok(kSample, s, L.p.samples - 1)).field("name", std::string(name));
    j.field("description", "synthetic drive, seed " + std::to_string(L.p.seed + s)).end_object();
  }
  return j.end_array().text() + "\n";
}

std::string sample_table(const Layout& L) {
  JsonWriter j;
  j.begin_array();
  for (uint32_t s = 0; s < L.p.scenes; ++s)
    for (uint32_t k = 0; k < L.p.samples; ++k) {
      j.begin_object().field("token", L.tok(kSample, s, k)).field("timestamp", L.sample_us(s, k));
      prev_next(j, k ? L.tok(kSample, s, k - 1) : "", k + 1 < L.p.samples ? L.tok(kSample, s, k + 1) : "");
      j.field("scene_token", L.tok(kScene, s)).end_object();
    }
  return j.end_array().text() + "\n";
}

void sample_data_record(JsonWriter& j, const Layout& L, uint32_t s, uint32_t k, uint32_t c, bool key) {
  const uint64_t ts = L.camera_us(s, k, c) + (key ? 0 : kSampleStepUs / 2);
  std::string file = L.image_name(s, k, c);
  if (!key) file = "sweeps" + file.substr(7, file.size() - 11) + "_sweep.jpg";  // listed, not written
  j.begin_object().field("token", L.tok(key ? kSampleData : kSweep, s * 1000 + k, c));
  j.field("sample_token", L.tok(kSample, s, k)).field("ego_pose_token", L.tok(kEgo, s * 1000 + k, c));
  j.field("calibrated_sensor_token", L.tok(kCalib, s, c)).field("timestamp", ts).field("fileformat", "jpg");
  j.field("is_key_frame", key).field("height", L.p.height).field("width", L.p.width).field("filename", file);
  prev_next(j, "", "").end_object();
}

std::string sample_data_table(const Layout& L) {
  JsonWriter j;
  j.begin_array();
  for (uint32_t s = 0; s < L.p.scenes; ++s)
    for (uint32_t k = 0; k < L.p.samples; ++k) {
      for (uint32_t c = 0; c < L.rig.n_cams; ++c) sample_data_record(j, L, s, k, c, true);
      for (uint32_t c = 0; c < L.rig.n_cams; ++c) sample_data_record(j, L, s, k, c, false);
      j.begin_object().field("token", L.tok(kLidar, s, k)).field("sample_token", L.tok(kSample, s, k));
      j.field("ego_pose_token", L.tok(kEgo, s * 1000 + k, 0)).field("calibrated_sensor_token", L.tok(kCalib, s, 99));
      j.field("timestamp", L.sample_us(s, k)).field("fileformat", "pcd").field("is_key_frame", true);
      j.field("height", 0).field("width", 0).field("filename", "samples/LIDAR_TOP/" + L.log_name(s) + "__LIDAR_TOP__" +
                                                               std::to_string(L.sample_us(s, k)) + ".pcd.bin");
      prev_next(j, "", "").end_object();
    }
  return j.end_array().text() + "\n";
}

// camera_intrinsic at the written image size: the rig's K moved by the same resize as the pixels.
std::string calibrated_sensor_table(const Layout& L) {
  JsonWriter j(3);
  j.begin_array();
  for (uint32_t s = 0; s < L.p.scenes; ++s) {
    for (uint32_t c = 0; c < L.rig.n_cams; ++c) {
      const RigCamera& cam = L.rig.cams[c];
      double K[9];
      scale_intrinsics(cam.K, cam.width, cam.height, L.p.width, L.p.height, K);
      // nuScenes calibrates per log: scene s's cameras sit 2 mm·s higher, so a reader sees a
      // new rig per scene (scene 0 is the rig file exactly).
      const double t[3] = {cam.translation[0], cam.translation[1], cam.translation[2] + 0.002 * s};
      j.begin_object().field("token", L.tok(kCalib, s, c)).field("sensor_token", L.tok(kSensor, c));
      vec(j, "translation", t, 3);
      vec(j, "rotation", cam.rotation, 4).key("camera_intrinsic").begin_array();
      for (int r = 0; r < 3; ++r) {
        j.begin_array();
        for (int col = 0; col < 3; ++col) j.value(K[3 * r + col]);
        j.end_array();
      }
      j.end_array().end_object();
    }
    const double t[3] = {0.94, 0.0, 1.84}, q[4] = {0.7071067811865476, 0, 0, -0.7071067811865476};
    j.begin_object().field("token", L.tok(kCalib, s, 99)).field("sensor_token", L.tok(kSensor, 99));
    vec(vec(j, "translation", t, 3), "rotation", q, 4).key("camera_intrinsic").begin_array().end_array().end_object();
  }
  return j.end_array().text() + "\n";
}

std::string sensor_table(const Layout& L) {
  JsonWriter j;
  j.begin_array();
  for (uint32_t c = 0; c < L.rig.n_cams; ++c)
    j.begin_object().field("token", L.tok(kSensor, c)).field("channel", std::string(L.rig.cams[c].name))
        .field("modality", "camera").end_object();
  j.begin_object().field("token", L.tok(kSensor, 99)).field("channel", "LIDAR_TOP").field("modality", "lidar").end_object();
  return j.end_array().text() + "\n";
}

// The ego pose of the synthetic drive (x, y, yaw in the frame-0 ego frame) as nuScenes writes
// one: translation and a rotation about z, [w, x, y, z].
std::string ego_pose_table(const Layout& L) {
  JsonWriter j(3);
  j.begin_array();
  for (uint32_t s = 0; s < L.p.scenes; ++s) {
    const DriveParams d = make_drive_params(L.p.seed + s);
    for (uint32_t k = 0; k < L.p.samples; ++k)
      for (uint32_t c = 0; c < L.rig.n_cams; ++c) {
        double x, y, yaw;
        ego_pose(d, k, &x, &y, &yaw);
        const double t[3] = {x, y, 0.0}, q[4] = {std::cos(yaw / 2), 0.0, 0.0, std::sin(yaw / 2)};
        j.begin_object().field("token", L.tok(kEgo, s * 1000 + k, c)).field("timestamp", L.camera_us(s, k, c));
        vec(vec(j, "rotation", q, 4), "translation", t, 3).end_object();
      }
  }
  return j.end_array().text() + "\n";
}

std::string log_table(const Layout& L) {
  JsonWriter j;
  j.begin_array();
  for (uint32_t s = 0; s < L.p.scenes; ++s)
    j.begin_object().field("token", L.tok(kLog, s)).field("logfile", L.log_name(s)).field("vehicle", "synthetic")
        .field("date_captured", "2018-08-01").field("location", "synthetic-world").end_object();
  return j.end_array().text() + "\n";
}

bool make_dir(const std::string& p) { return ::mkdir(p.c_str(), 0755) == 0 || errno == EEXIST; }

Status write_tables(const Layout& L) {
  const std::string dir = L.p.out + "/" + L.p.version;
  if (!make_dir(L.p.out) || !make_dir(dir))
    return make_status(StatusCode::kIoError, "cannot create %s: %s", dir.c_str(), std::strerror(errno));
  const std::pair<const char*, std::string> tables[] = {
      {"scene", scene_table(L)},   {"sample", sample_table(L)}, {"sample_data", sample_data_table(L)},
      {"calibrated_sensor", calibrated_sensor_table(L)}, {"sensor", sensor_table(L)},
      {"ego_pose", ego_pose_table(L)}, {"log", log_table(L)}};
  for (const auto& [name, text] : tables) DTRT_RETURN_IF_ERROR(write_whole_file(dir + "/" + name + ".json", text));
  return Status::Ok();
}

// One camera image of one sample: the synthetic scene rendered for the rig camera, as JPEG.
Status write_image(const Layout& L, uint32_t s, uint32_t k, uint32_t c) {
  SceneSpec spec;
  spec.seed = L.p.seed + s, spec.frame = k;
  const SyntheticScene scene = make_synthetic_scene(spec);
  std::vector<uint8_t> rgb(size_t{3} * L.p.width * L.p.height), jpg;
  DTRT_RETURN_IF_ERROR(render_synthetic_camera_rgb8(scene, L.rig.cams[c], L.p.height, L.p.width, rgb.data(), 3 * L.p.width));
  DTRT_RETURN_IF_ERROR(encode_jpeg_rgb(rgb.data(), L.p.width, L.p.height, L.p.quality, &jpg));
  return write_whole_file(L.p.out + "/" + L.image_name(s, k, c), jpg.data(), jpg.size());
}

Status write_images(const Layout& L) {
  if (!make_dir(L.p.out) || !make_dir(L.p.out + "/samples")) return make_status(StatusCode::kIoError, "cannot create %s/samples", L.p.out.c_str());
  for (uint32_t c = 0; c < L.rig.n_cams; ++c)
    if (!make_dir(L.p.out + "/samples/" + L.rig.cams[c].name))
      return make_status(StatusCode::kIoError, "cannot create %s/samples/%s", L.p.out.c_str(), L.rig.cams[c].name);
  const uint32_t n = L.p.scenes * L.p.samples * L.rig.n_cams;
  std::atomic<uint32_t> next{0};
  std::vector<Status> errors(static_cast<size_t>(L.p.threads));
  auto work = [&](int t) {
    for (uint32_t i = next++; i < n && errors[static_cast<size_t>(t)].ok(); i = next++)
      errors[static_cast<size_t>(t)] = write_image(L, i / (L.p.samples * L.rig.n_cams), i / L.rig.n_cams % L.p.samples,
                                                   i % L.rig.n_cams);
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < L.p.threads; ++t) pool.emplace_back(work, t);
  for (std::thread& th : pool) th.join();
  for (const Status& st : errors) DTRT_RETURN_IF_ERROR(st);
  return Status::Ok();
}

}  // namespace

int main(int argc, char** argv) {
  Cli cli("dt-make-nuscenes", "Writes a small dataset in the nuScenes layout (tables and JPEG key frames) from the "
                              "synthetic world: the test fixture of the dataset reader (docs/datasets.md).");
  Params p;
  const std::string dir = data_dir();
  std::string rig_path = dir.empty() ? "" : dir + "/rigs/nuscenes6_native.json";
  cli.out(&p.out, "DIR", "dataset root to write").required();
  cli.rig(&rig_path, true, "camera rig whose cameras are rendered (default: nuscenes6_native.json)");
  cli.number("--seed", &p.seed, uint64_t{0}, UINT64_MAX - 100000, "first drive seed; also fixes every token");
  cli.number("--scenes", &p.scenes, 1u, 1000u, "scenes (drives SEED ... SEED+N-1)");
  cli.number("--samples", &p.samples, 1u, 1000u, "key-frame samples per scene (0.5 s apart)");
  cli.size("--size", &p.width, &p.height, 16, 16, 4096, "image size WxH (nuScenes: 1600x900)");
  cli.number("--quality", &p.quality, 1, 100, "JPEG quality");
  cli.text("--table-dir", &p.version, "NAME", "table directory name (v1.0-...)");
  cli.threads(&p.threads, 1, "images rendered at the same time");
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  if (p.version.rfind("v1.0-", 0) != 0 || p.version.find('/') != std::string::npos) {
    std::fprintf(stderr, "dt-make-nuscenes: --table-dir '%s' must be v1.0-NAME\n", p.version.c_str());
    return kExitUsage;
  }
  Layout L{p, {}, Tokens{p.seed}};
  Status st = load_rig_file(rig_path, &L.rig);
  if (st.ok()) st = write_images(L);
  if (st.ok()) st = write_tables(L);  // last: a dataset with tables has its images
  if (!st.ok()) {
    std::fprintf(stderr, "dt-make-nuscenes: %s\n", st.message);
    return kExitError;
  }
  std::printf("dt-make-nuscenes: %s: %u scenes x %u samples x %u cameras (%ux%u JPEG) in %s\n", p.out.c_str(),
              p.scenes, p.samples, L.rig.n_cams, p.width, p.height, p.version.c_str());
  return kExitOk;
}
