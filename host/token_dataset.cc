#include "host/token_dataset.h"

#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <future>
#include <stdexcept>

#include "host/json.h"
#include "host/output_file.h"
#include "host/provenance.h"
#include "host/regular_file.h"
#include "host/sha256.h"
#include "host/token_shard.h"

namespace dtrt {

namespace {

struct ManifestError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

void bad_list(JsonWriter& j, const char* key, const std::vector<NuScenesBadSample>& bad) {
  j.key(key).begin_array();
  for (const NuScenesBadSample& b : bad) j.begin_object().field("token", b.token).field("error", b.error).end_object();
  j.end_array();
}

const JsonValue& member(const JsonValue& o, const char* key, JsonValue::Type t) {
  const JsonValue* v = o.is_object() ? o.get(key) : nullptr;
  if (!v || v->type != t) throw ManifestError(std::string("field '") + key + "' missing or not a " + json_type_name(t));
  return *v;
}
std::string text(const JsonValue& o, const char* key) { return member(o, key, JsonValue::Type::kString).text; }
uint64_t whole(const JsonValue& o, const char* key) {
  uint64_t v = 0;
  if (!member(o, key, JsonValue::Type::kNumber).as_uint64(&v))
    throw ManifestError(std::string("field '") + key + "' must be a non-negative integer");
  return v;
}
std::vector<std::string> texts(const JsonValue& o, const char* key) {
  std::vector<std::string> out;
  for (const JsonValue& v : member(o, key, JsonValue::Type::kArray).items) {
    if (!v.is_string()) throw ManifestError(std::string("field '") + key + "' must hold strings");
    out.push_back(v.text);
  }
  return out;
}
std::vector<NuScenesBadSample> bads(const JsonValue& o, const char* key) {
  std::vector<NuScenesBadSample> out;
  for (const JsonValue& v : member(o, key, JsonValue::Type::kArray).items) out.push_back({text(v, "token"), text(v, "error")});
  return out;
}

ShardRecord parse_shard(const JsonValue& v) {
  ShardRecord r;
  r.index = static_cast<uint32_t>(whole(v, "index"));
  r.file = text(v, "file"), r.sha256 = text(v, "sha256");
  r.bytes = whole(v, "bytes");
  r.samples = texts(v, "samples");
  r.bad = bads(v, "bad");
  return r;
}

}  // namespace

std::string manifest_to_json(const TokenManifest& m) {
  JsonWriter j(3);
  j.begin_object().field("format", m.format).field("dataset", m.dataset).field("version_dir", m.version_dir);
  j.field("model_sha256", m.model_sha256).field("precision", m.precision).field("dtype", m.dtype);
  j.field("shard_size", m.shard_size).field("n_shards", m.n_shards).field("n_samples", m.n_samples);
  j.field("plan_sha256", m.plan_sha256).key("cameras").begin_array();
  for (const std::string& c : m.cameras) j.value(c);
  j.end_array();
  bad_list(j, "bad", m.bad);
  j.key("shards").begin_array();
  for (const ShardRecord& r : m.shards) {
    j.begin_object().field("index", r.index).field("file", r.file).field("bytes", r.bytes).field("sha256", r.sha256);
    j.key("samples").begin_array();
    for (const std::string& s : r.samples) j.value(s);
    j.end_array();
    bad_list(j, "bad", r.bad);
    j.end_object();
  }
  return j.end_array().end_object().text() + "\n";
}

Status parse_manifest(const std::string& json, TokenManifest* out) {
  JsonValue doc;
  std::string err;
  if (!parse_json(json, &doc, &err)) return make_status(StatusCode::kInvalidArgument, "manifest: %s", err.c_str());
  try {
    TokenManifest m;
    m.format = text(doc, "format");
    if (m.format != kTokenDatasetFormat) throw ManifestError("format '" + json_printable(m.format) + "', want " + kTokenDatasetFormat);
    m.dataset = text(doc, "dataset"), m.version_dir = text(doc, "version_dir");
    m.model_sha256 = text(doc, "model_sha256"), m.precision = text(doc, "precision"), m.dtype = text(doc, "dtype");
    m.plan_sha256 = text(doc, "plan_sha256");
    m.shard_size = static_cast<uint32_t>(whole(doc, "shard_size")), m.n_shards = static_cast<uint32_t>(whole(doc, "n_shards"));
    m.n_samples = whole(doc, "n_samples");
    m.cameras = texts(doc, "cameras");
    m.bad = bads(doc, "bad");
    for (const JsonValue& v : member(doc, "shards", JsonValue::Type::kArray).items) m.shards.push_back(parse_shard(v));
    *out = std::move(m);
    return Status::Ok();
  } catch (const ManifestError& e) {
    return make_status(StatusCode::kInvalidArgument, "manifest: %s", e.what());
  }
}

namespace {

std::string shard_file(uint32_t k) {
  char name[40];
  std::snprintf(name, sizeof name, "shard_%06u.safetensors", k);
  return name;
}

// What this run is: a re-run must be the same one to reuse its shards.
TokenManifest plan(const NuScenesIndex& d, const std::string& model_sha256, const std::string& precision,
                   const TokenDatasetOptions& o) {
  TokenManifest m;
  m.dataset = d.root, m.version_dir = d.version_dir;
  m.model_sha256 = model_sha256;
  m.precision = precision;
  m.dtype = shard_dtype_name(o.dtype);
  m.shard_size = o.shard_size;
  m.n_samples = d.samples.size();
  m.n_shards = static_cast<uint32_t>((d.samples.size() + o.shard_size - 1) / o.shard_size);
  if (!d.samples.empty())
    for (const NuScenesCamera& c : d.samples[0].cams) m.cameras.push_back(c.channel);
  m.bad = d.bad;
  Sha256 h;  // the dataset order: the sample tokens, one per line
  for (const NuScenesSample& s : d.samples) h.update((s.token + "\n").data(), s.token.size() + 1);
  uint8_t digest[32];
  h.final(digest);
  m.plan_sha256 = sha256_text(digest);
  return m;
}

Status same_run(const TokenManifest& old, const TokenManifest& now, const std::string& path) {
  const char* what = old.plan_sha256 != now.plan_sha256 ? "dataset (its samples or their order)"
                     : old.model_sha256 != now.model_sha256 ? "model"
                     : old.dtype != now.dtype ? "token dtype"
                     : old.shard_size != now.shard_size ? "shard size"
                     : old.cameras != now.cameras ? "camera order" : nullptr;
  if (!what) return Status::Ok();
  return make_status(StatusCode::kInvalidArgument, "%s is a run with another %s: use another output directory", path.c_str(),
                     what);
}

// A listed shard counts only while its file is exactly what the manifest says, under the
// name its index gives (a manifest naming another file, "../x" say, is not trusted).
bool shard_intact(const std::string& dir, const ShardRecord& r) {
  if (r.file.empty()) return r.samples.empty() && !r.bad.empty();
  if (r.file != shard_file(r.index)) return false;
  std::vector<uint8_t> bytes;
  if (!read_regular_file(dir + "/" + r.file, &bytes).ok() || bytes.size() != r.bytes) return false;
  uint8_t digest[32];
  sha256(bytes.data(), bytes.size(), digest);
  return sha256_text(digest) == r.sha256;
}

Status load_previous(const std::string& dir, const TokenManifest& now, TokenManifest* m) {
  const std::string path = dir + "/manifest.json";
  struct stat st;
  *m = now;
  if (::stat(path.c_str(), &st) != 0) return Status::Ok();  // a new run
  std::string json;
  TokenManifest old;
  DTRT_RETURN_IF_ERROR(read_regular_file(path, &json, 1u << 30, "manifest"));
  Status s = parse_manifest(json, &old);
  if (!s.ok()) return make_status(s.code, "%s: %s", path.c_str(), s.message);
  DTRT_RETURN_IF_ERROR(same_run(old, now, path));
  for (const ShardRecord& r : old.shards)  // each index once: a repeated record would list its samples twice
    if (r.index < now.n_shards && !find_token_shard(*m, r.index) && shard_intact(dir, r)) m->shards.push_back(r);
  return Status::Ok();
}

// One sample decoded ahead (JPEG decoding and preprocessing on a second thread while the
// tokenizer runs): two input buffers, at most one load in flight, so memory stays bounded
// at two frame sets whatever the shard size.
class Prefetch {
 public:
  Prefetch(const NuScenesIndex& d, const DatasetTokenizer& tok) : d_(d), tok_(tok) {
    for (Slot& s : slot_) s.input.resize(tok.input_floats());
  }
  ~Prefetch() {
    for (Slot& s : slot_)
      if (s.pending.valid()) s.pending.wait();
  }
  void start(size_t index) {
    Slot& s = slot_[index & 1];
    s.pending = std::async(std::launch::async, [this, &s, index] { return tok_.load_into(d_, index, s.input.data(), &s.rig); });
  }
  // Waits for sample `index` (started before): its status, input and rig.
  Status get(size_t index, const float** input, const Rig** rig) {
    Slot& s = slot_[index & 1];
    *input = s.input.data(), *rig = &s.rig;
    return s.pending.get();
  }

 private:
  struct Slot {
    std::vector<float> input;
    Rig rig;
    std::future<Status> pending;
  };
  const NuScenesIndex& d_;
  const DatasetTokenizer& tok_;
  Slot slot_[2];
};

}  // namespace

const ShardRecord* find_token_shard(const TokenManifest& m, uint32_t k) {
  for (const ShardRecord& r : m.shards)
    if (r.index == k) return &r;
  return nullptr;
}

// Temporary files of a killed run (host/output_file.h names them ".NAME.tmp.PID.N").
void remove_stale_temporaries(const std::string& dir) {
  DIR* d = ::opendir(dir.c_str());
  if (!d) return;
  std::vector<std::string> stale;
  while (const dirent* e = ::readdir(d)) {
    const std::string n = e->d_name;
    if ((n.rfind(".shard_", 0) == 0 || n.rfind(".manifest.json.tmp.", 0) == 0) && n.find(".tmp.") != std::string::npos)
      stale.push_back(n);
  }
  ::closedir(d);
  for (const std::string& n : stale) ::unlink((dir + "/" + n).c_str());
}

Status open_token_dataset(const NuScenesIndex& d, const std::string& model_sha256, const std::string& precision,
                          const TokenDatasetOptions& o, TokenManifest* m) {
  if (!m || o.shard_size == 0 || o.out_dir.empty())
    return make_status(StatusCode::kInvalidArgument, "open_token_dataset: bad arguments");
  try {
    if (::mkdir(o.out_dir.c_str(), 0755) != 0 && errno != EEXIST)
      return make_status(StatusCode::kIoError, "cannot create %s: %s", o.out_dir.c_str(), std::strerror(errno));
    DTRT_RETURN_IF_ERROR(load_previous(o.out_dir, plan(d, model_sha256, precision, o), m));
    remove_stale_temporaries(o.out_dir);
    return write_whole_file(o.out_dir + "/manifest.json", manifest_to_json(*m));
  } catch (const std::exception& e) {
    return make_status(StatusCode::kIoError, "token dataset %s: %s", o.out_dir.c_str(), e.what());
  }
}

// Shard k: its samples tokenised, the file written whole.
Status make_token_shard(const NuScenesIndex& d, DatasetTokenizer* tok, const TokenDatasetOptions& o, uint32_t k,
                        ShardRecord* out, bool* interrupted) {
  if (!tok || !out || !interrupted || o.shard_size == 0 || o.out_dir.empty())
    return make_status(StatusCode::kInvalidArgument, "make_token_shard: bad arguments");
  *interrupted = false;
  try {
    ShardRecord r;
    r.index = k;
    std::vector<SampleTokens> got;
    std::vector<std::string> scenes;
    const size_t begin = std::min<size_t>(d.samples.size(), size_t{k} * o.shard_size);
    const size_t end = std::min<size_t>(d.samples.size(), size_t{k + 1} * o.shard_size);
    Prefetch ahead(d, *tok);
    if (begin < end) ahead.start(begin);
    for (size_t i = begin; i < end; ++i) {
      const float* input = nullptr;
      const Rig* rig = nullptr;
      Status s = ahead.get(i, &input, &rig);
      if (o.stop && *o.stop) return *interrupted = true, Status::Ok();
      if (i + 1 < end) ahead.start(i + 1);  // the other slot: decodes while this one tokenises
      SampleTokens t;
      if (s.ok()) s = tok->run_loaded(d, i, input, *rig, &t);
      if (!s.ok()) {
        r.bad.push_back({d.samples[i].token, s.message});
        continue;
      }
      r.samples.emplace_back(t.provenance.sample_id);
      scenes.push_back(d.samples[i].scene_name);
      got.push_back(std::move(t));
    }
    if (!got.empty()) {
      std::vector<uint8_t> bytes;
      DTRT_RETURN_IF_ERROR(encode_token_shard(got, scenes, o.dtype, k, &bytes));
      r.file = shard_file(k), r.bytes = bytes.size();
      uint8_t digest[32];
      sha256(bytes.data(), bytes.size(), digest);
      r.sha256 = sha256_text(digest);
      DTRT_RETURN_IF_ERROR(write_whole_file(o.out_dir + "/" + r.file, bytes.data(), bytes.size()));
    }
    *out = std::move(r);
    return Status::Ok();
  } catch (const std::exception& e) {
    return make_status(StatusCode::kIoError, "token dataset %s: shard %u: %s", o.out_dir.c_str(), k, e.what());
  }
}

Status record_token_shard(const std::string& out_dir, const ShardRecord& r, TokenManifest* m) {
  if (!m) return make_status(StatusCode::kInvalidArgument, "record_token_shard: bad arguments");
  try {
    if (find_token_shard(*m, r.index)) return Status::Ok();  // made twice (a re-run task): the same bytes, listed once
    m->shards.push_back(r);
    std::sort(m->shards.begin(), m->shards.end(), [](const ShardRecord& a, const ShardRecord& b) { return a.index < b.index; });
    return write_whole_file(out_dir + "/manifest.json", manifest_to_json(*m));
  } catch (const std::exception& e) {
    return make_status(StatusCode::kIoError, "token dataset %s: %s", out_dir.c_str(), e.what());
  }
}

Status tokenize_to_shards(const NuScenesIndex& d, DatasetTokenizer* tok, const TokenDatasetOptions& o,
                          TokenDatasetReport* rep) {
  if (!tok || !rep || o.shard_size == 0 || o.out_dir.empty())
    return make_status(StatusCode::kInvalidArgument, "tokenize_to_shards: bad arguments");
  const double t0 = now_seconds();
  *rep = TokenDatasetReport();
  TokenManifest m;
  DTRT_RETURN_IF_ERROR(open_token_dataset(d, sha256_text(tok->model_sha256()),
                                          model_precision_name(static_cast<uint32_t>(tok->precision())), o, &m));
  rep->shards = m.n_shards;
  for (uint32_t k = 0; k < m.n_shards && !rep->interrupted; ++k) {
    if (const ShardRecord* done = find_token_shard(m, k)) {
      ++rep->skipped;
      if (o.on_shard) o.on_shard(*done, true);
      continue;
    }
    ShardRecord r;
    DTRT_RETURN_IF_ERROR(make_token_shard(d, tok, o, k, &r, &rep->interrupted));
    if (rep->interrupted) break;
    DTRT_RETURN_IF_ERROR(record_token_shard(o.out_dir, r, &m));
    ++rep->written;
    rep->samples_written += r.samples.size();
    if (o.on_shard) o.on_shard(r, false);
  }
  rep->bad = m.bad;
  for (const ShardRecord& r : m.shards) rep->bad.insert(rep->bad.end(), r.bad.begin(), r.bad.end());
  rep->seconds = now_seconds() - t0;
  return Status::Ok();
}

}  // namespace dtrt
