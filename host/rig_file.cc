#include "host/rig_file.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>

#include "host/json.h"
#include "host/regular_file.h"
#include "runtime/geometry/view_geometry.h"

namespace dtrt {

namespace {

constexpr uint32_t kMaxImageSide = 65535;
constexpr size_t kMaxRigFileBytes = 1u << 20;

// The message of a Status without its "<code name>: " prefix.
std::string status_text(const Status& st) {
  std::string m = st.message;
  std::string prefix = std::string(status_code_name(st.code)) + ": ";
  if (m.compare(0, prefix.size(), prefix) == 0) m.erase(0, prefix.size());
  return m;
}

// Copies a JSON string into a fixed char array; false if it does not fit or has a NUL.
template <size_t N>
bool copy_name(const std::string& s, char (&dst)[N]) {
  if (s.size() >= N || s.find('\0') != std::string::npos) return false;
  std::memset(dst, 0, N);
  std::memcpy(dst, s.data(), s.size());
  return true;
}

bool read_numbers(const JsonValue* v, size_t n, double* out) {
  if (!v || !v->is_array() || v->items.size() != n) return false;
  for (size_t i = 0; i < n; ++i) {
    if (!v->items[i].is_number() || !std::isfinite(v->items[i].number)) return false;
    out[i] = v->items[i].number;
  }
  return true;
}

class RigParser {
 public:
  bool parse(const std::string& text, Rig* rig) {
    JsonValue root;
    std::string jerr;
    if (!parse_json(text, &root, &jerr)) return fail("invalid JSON: " + jerr);
    if (!root.is_object()) return fail(std::string("top level must be an object, got ") +
                                       json_type_name(root.type));
    for (const std::string& k : root.keys)
      if (k != "name" && k != "cameras" && k != "about")
        return fail("unknown top-level field \"" + json_printable(k, 32) + "\"");
    const JsonValue* name = root.get("name");
    if (!name) return fail("missing \"name\"");
    if (!name->is_string()) return fail(std::string("\"name\" must be a string, got ") + json_type_name(name->type));
    if (name->text.empty()) return fail("\"name\" is empty");
    if (!copy_name(name->text, rig->name))
      return fail("name \"" + json_printable(name->text, 40) + "\" is too long (at most " +
                  std::to_string(sizeof rig->name - 1) + " bytes) or contains NUL");
    const JsonValue* about = root.get("about");
    if (about && !about->is_string()) return fail("\"about\" must be a string");
    const JsonValue* cams = root.get("cameras");
    if (!cams) return fail("missing \"cameras\"");
    if (!cams->is_array()) return fail(std::string("\"cameras\" must be an array, got ") + json_type_name(cams->type));
    if (cams->items.empty()) return fail("no cameras");
    if (cams->items.size() > kMaxCams)
      return fail(std::to_string(cams->items.size()) + " cameras, at most " + std::to_string(kMaxCams));
    rig->n_cams = static_cast<uint32_t>(cams->items.size());
    for (uint32_t c = 0; c < rig->n_cams; ++c)
      if (!parse_camera(cams->items[c], c, &rig->cams[c])) return false;
    for (uint32_t a = 0; a < rig->n_cams; ++a)
      for (uint32_t b = 0; b < a; ++b)
        if (std::strcmp(rig->cams[a].name, rig->cams[b].name) == 0)
          return fail("camera " + std::to_string(a) + " (" + rig->cams[a].name +
                      "): same name as camera " + std::to_string(b));
    return true;
  }

  const std::string& error() const { return err_; }

 private:
  bool fail(const std::string& m) {
    err_ = m;
    return false;
  }

  bool parse_camera(const JsonValue& v, uint32_t c, RigCamera* cam) {
    std::string label = "camera " + std::to_string(c);
    if (!v.is_object()) return fail(label + ": must be an object, got " + json_type_name(v.type));
    // The name first, so that every later message can say which camera it is.
    const JsonValue* name = v.get("name");
    if (!name) return fail(label + ": missing \"name\"");
    if (!name->is_string()) return fail(label + ": \"name\" must be a string, got " + json_type_name(name->type));
    if (name->text.empty()) return fail(label + ": \"name\" is empty");
    if (!copy_name(name->text, cam->name))
      return fail(label + ": name \"" + json_printable(name->text, 40) + "\" is too long (at most " +
                  std::to_string(sizeof cam->name - 1) + " bytes) or contains NUL");
    label += " (" + json_printable(name->text, 31) + ")";
    for (const std::string& k : v.keys)
      if (k != "name" && k != "image_size" && k != "K" && k != "translation" && k != "rotation" &&
          k != "source")
        return fail(label + ": unknown field \"" + json_printable(k, 32) + "\"");
    static const char* const kRequired[] = {"image_size", "K", "translation", "rotation"};
    for (const char* k : kRequired)
      if (!v.get(k)) return fail(label + ": missing \"" + k + "\"");

    const JsonValue* size = v.get("image_size");
    uint64_t wh[2] = {0, 0};
    if (!size->is_array() || size->items.size() != 2 || !size->items[0].as_uint64(&wh[0]) ||
        !size->items[1].as_uint64(&wh[1]))
      return fail(label + ": image_size must be [W, H] integers");
    if (wh[0] == 0 || wh[1] == 0 || wh[0] > kMaxImageSide || wh[1] > kMaxImageSide)
      return fail(label + ": image_size [" + std::to_string(wh[0]) + ", " + std::to_string(wh[1]) +
                  "] must be positive and at most " + std::to_string(kMaxImageSide));
    cam->width = static_cast<uint32_t>(wh[0]);
    cam->height = static_cast<uint32_t>(wh[1]);

    const JsonValue* k = v.get("K");
    bool k_ok = k->is_array() && k->items.size() == 3;
    for (size_t r = 0; k_ok && r < 3; ++r) k_ok = read_numbers(&k->items[r], 3, cam->K + 3 * r);
    if (!k_ok) return fail(label + ": K must be 3x3 numbers");
    if (!read_numbers(v.get("translation"), 3, cam->translation))
      return fail(label + ": translation must be 3 numbers [x, y, z]");
    if (!read_numbers(v.get("rotation"), 4, cam->rotation))
      return fail(label + ": rotation must be 4 numbers [w, x, y, z]");

    const JsonValue* src = v.get("source");
    std::string source = "synthetic";
    if (src) {
      if (!src->is_string()) return fail(label + ": \"source\" must be a string, got " + json_type_name(src->type));
      source = src->text;
    }
    if (source.empty()) return fail(label + ": \"source\" is empty");
    if (!copy_name(source, cam->source))
      return fail(label + ": source is too long (at most " + std::to_string(sizeof cam->source - 1) +
                  " bytes) or contains NUL");
    return true;
  }

  std::string err_;
};

bool parse_rig_text(const std::string& text, Rig* out, std::string* err, std::vector<std::string>* warnings) {
  try {
    Rig rig;
    std::memset(&rig, 0, sizeof rig);
    RigParser p;
    if (!p.parse(text, &rig)) {
      *err = p.error();
      return false;
    }
    Status st = validate_rig(rig);
    if (st.ok()) st = check_rig_plausible(rig, warnings);
    if (!st.ok()) {
      *err = json_printable(status_text(st), 200);  // a message may quote a camera's name
      return false;
    }
    *out = rig;
    return true;
  } catch (const std::exception& e) {
    *err = std::string("parsing failed: ") + e.what();
    return false;
  }
}

}  // namespace

Status parse_rig_json(const std::string& text, Rig* out, std::vector<std::string>* warnings) {
  if (!out) return make_status(StatusCode::kInvalidArgument, "parse_rig_json: null output");
  std::string err;
  if (!parse_rig_text(text, out, &err, warnings)) return make_status(StatusCode::kBadRig, "%s", err.c_str());
  return Status::Ok();
}

Status load_rig_file(const std::string& path, Rig* out, std::vector<std::string>* warnings) {
  if (!out) return make_status(StatusCode::kInvalidArgument, "load_rig_file: null output");
  try {
    const std::string p = json_printable(path, 96);
    std::string text;
    // A rig is small: a larger file is not one (and is not read whole).
    DTRT_RETURN_IF_ERROR(read_regular_file(path, &text, kMaxRigFileBytes, "rig file"));
    std::string err;
    if (!parse_rig_text(text, out, &err, warnings))
      return make_status(StatusCode::kBadRig, "%s: %s", p.c_str(), err.c_str());
    return Status::Ok();
  } catch (const std::exception& e) {
    return make_status(StatusCode::kIoError, "rig file: %s", e.what());
  }
}

Status check_rig_for_model(const Rig& rig, const ModelConfig& cfg) {
  if (rig.n_cams == cfg.n_cams) return Status::Ok();
  return make_status(StatusCode::kBadRig, "rig '%s' has %u cameras, the %s model has %u: give a rig with one camera "
                     "per model input", json_printable(rig.name, 48).c_str(), rig.n_cams, cfg.preset, cfg.n_cams);
}

namespace {

// A focal length f on an image side of n pixels gives a field of view of 2·atan(n / 2f).
bool focal_plausible(double f, uint32_t n) {
  const double fov_deg = 2.0 * std::atan(static_cast<double>(n) / (2.0 * f)) * 180.0 / M_PI;
  return fov_deg >= 1.0 && fov_deg <= 170.0;
}

std::string camera_label(const RigCamera& cam, uint32_t c) {
  return "camera " + std::to_string(c) + " (" + printable_name(cam.name) + ")";
}

}  // namespace

Status check_rig_plausible(const Rig& rig, std::vector<std::string>* warnings) {
  for (uint32_t c = 0; c < rig.n_cams && c < kMaxCams; ++c) {
    const RigCamera& cam = rig.cams[c];
    const std::string label = camera_label(cam, c);
    const double fx = cam.K[0], fy = cam.K[4], cx = cam.K[2], cy = cam.K[5];
    if (!focal_plausible(fx, cam.width) || !focal_plausible(fy, cam.height))
      return make_status(StatusCode::kBadRig, "%s: K: fx %g, fy %g on a %ux%u image give a field of view outside 1..170 "
                         "degrees (is K for another image size?)", label.c_str(), fx, fy, cam.width, cam.height);
    if (!warnings) continue;
    if (cx < 0 || cy < 0 || cx > cam.width || cy > cam.height)
      warnings->push_back(label + ": principal point (" + json_number(cx) + ", " + json_number(cy) + ") lies outside its " +
                          std::to_string(cam.width) + "x" + std::to_string(cam.height) + " image");
    const double* q = cam.rotation;
    const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (std::fabs(norm - 1.0) > kRigQuaternionTolerance)
      warnings->push_back(label + ": rotation quaternion has norm " + json_number(norm) +
                          ", not 1; it is normalised before use (is it [w, x, y, z]?)");
  }
  return Status::Ok();
}

Status check_rig_sees_bev(const ModelConfig& cfg, const Rig& rig) {
  std::vector<uint8_t> cells(static_cast<size_t>(rig.n_cams) * cfg.bev_h * cfg.bev_w);
  compute_cell_visibility(cfg, rig, cells.data());
  const size_t n = static_cast<size_t>(cfg.bev_h) * cfg.bev_w;
  for (uint32_t c = 0; c < rig.n_cams; ++c) {
    bool any = false;
    for (size_t i = 0; i < n && !any; ++i) any = cells[c * n + i] != 0;
    if (!any)
      return make_status(StatusCode::kBadRig, "%s sees no BEV cell of the model's range (x %g..%g m, y %g..%g m): check its "
                         "rotation and translation", camera_label(rig.cams[c], c).c_str(), cfg.pc_range[0],
                         cfg.pc_range[3], cfg.pc_range[1], cfg.pc_range[4]);
  }
  return Status::Ok();
}

bool is_safe_file_name(const char* name) {
  const size_t n = std::strlen(name);
  if (n == 0 || n > 31 || name[0] == '.') return false;
  for (size_t i = 0; i < n; ++i) {
    const char ch = name[i];
    const bool ok = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '.' ||
                    ch == '_' || ch == '-';
    if (!ok) return false;
  }
  return true;
}

std::string printable_name(const char* name) { return json_printable(name, 64); }

namespace {
std::string numbers(const double* v, int n) {
  std::string s = "[";
  for (int i = 0; i < n; ++i) {
    if (i) s += ", ";
    s += json_number(v[i]);
  }
  return s + "]";
}

// Fixed char arrays that may lack a NUL (rig_to_json does not require a valid rig).
template <size_t N>
std::string fixed(const char (&s)[N]) {
  size_t n = 0;
  while (n < N && s[n]) ++n;
  return std::string(s, n);
}
}  // namespace

std::string rig_to_json(const Rig& rig) {
  std::string s = "{\n  \"name\": " + json_quote(fixed(rig.name)) + ",\n  \"cameras\": [\n";
  const uint32_t n = rig.n_cams < kMaxCams ? rig.n_cams : kMaxCams;
  for (uint32_t c = 0; c < n; ++c) {
    const RigCamera& cam = rig.cams[c];
    s += "    {\"name\": " + json_quote(fixed(cam.name)) + ", \"image_size\": [" +
         std::to_string(cam.width) + ", " + std::to_string(cam.height) + "], \"source\": " +
         json_quote(fixed(cam.source)) + ",\n";
    s += "     \"K\": [" + numbers(cam.K, 3) + ", " + numbers(cam.K + 3, 3) + ", " + numbers(cam.K + 6, 3) +
         "],\n";
    s += "     \"translation\": " + numbers(cam.translation, 3) + ",\n";
    s += "     \"rotation\": " + numbers(cam.rotation, 4) + "}";
    s += c + 1 < n ? ",\n" : "\n";
  }
  s += "  ]\n}\n";
  return s;
}

}  // namespace dtrt
