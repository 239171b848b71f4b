#include "host/token_dataset.h"

#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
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
TokenManifest plan(const NuScenesIndex& d, const DatasetTokenizer& tok, const TokenDatasetOptions& o,
                   const std::vector<std::string>& cameras) {
  TokenManifest m;
  m.dataset = d.root, m.version_dir = d.version_dir;
  m.model_sha256 = sha256_text(tok.model_sha256());
  m.precision = model_precision_name(static_cast<uint32_t>(tok.precision()));
  m.dtype = shard_dtype_name(o.dtype);
  m.shard_size = o.shard_size;
  m.n_samples = d.samples.size();
  m.n_shards = static_cast<uint32_t>((d.samples.size() + o.shard_size - 1) / o.shard_size);
  m.cameras = cameras;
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

const ShardRecord* finished(const TokenManifest& m, uint32_t k) {
  for (const ShardRecord& r : m.shards)
    if (r.index == k) return &r;
  return nullptr;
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
    if (r.index < now.n_shards && !finished(*m, r.index) && shard_intact(dir, r)) m->shards.push_back(r);
  return Status::Ok();
}

// Shard k: its samples tokenised, the file written, then the manifest listing it.
Status make_shard(const NuScenesIndex& d, DatasetTokenizer* tok, const TokenDatasetOptions& o, uint32_t k,
                  TokenManifest* m, TokenDatasetReport* rep) {
  ShardRecord r;
  r.index = k;
  std::vector<SampleTokens> got;
  std::vector<std::string> scenes;
  const size_t end = std::min<size_t>(d.samples.size(), size_t{k + 1} * o.shard_size);
  for (size_t i = size_t{k} * o.shard_size; i < end; ++i) {
    if (o.stop && *o.stop) return rep->interrupted = true, Status::Ok();
    SampleTokens t;
    const Status s = tok->tokenize(d, i, &t);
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
  m->shards.push_back(r);
  std::sort(m->shards.begin(), m->shards.end(), [](const ShardRecord& a, const ShardRecord& b) { return a.index < b.index; });
  DTRT_RETURN_IF_ERROR(write_whole_file(o.out_dir + "/manifest.json", manifest_to_json(*m)));
  ++rep->written;
  rep->samples_written += r.samples.size();
  if (o.on_shard) o.on_shard(r, false);
  return Status::Ok();
}

}  // namespace

Status tokenize_to_shards(const NuScenesIndex& d, DatasetTokenizer* tok, const TokenDatasetOptions& o,
                          TokenDatasetReport* rep) {
  if (!tok || !rep || o.shard_size == 0 || o.out_dir.empty())
    return make_status(StatusCode::kInvalidArgument, "tokenize_to_shards: bad arguments");
  try {
    const double t0 = now_seconds();
    *rep = TokenDatasetReport();
    if (::mkdir(o.out_dir.c_str(), 0755) != 0 && errno != EEXIST)
      return make_status(StatusCode::kIoError, "cannot create %s: %s", o.out_dir.c_str(), std::strerror(errno));
    std::vector<std::string> cameras;
    if (!d.samples.empty())
      for (const NuScenesCamera& c : d.samples[0].cams) cameras.push_back(c.channel);
    TokenManifest m;
    DTRT_RETURN_IF_ERROR(load_previous(o.out_dir, plan(d, *tok, o, cameras), &m));
    remove_stale_temporaries(o.out_dir);
    DTRT_RETURN_IF_ERROR(write_whole_file(o.out_dir + "/manifest.json", manifest_to_json(m)));
    rep->shards = m.n_shards;
    for (uint32_t k = 0; k < m.n_shards && !rep->interrupted; ++k) {
      if (const ShardRecord* done = finished(m, k)) {
        ++rep->skipped;
        if (o.on_shard) o.on_shard(*done, true);
        continue;
      }
      DTRT_RETURN_IF_ERROR(make_shard(d, tok, o, k, &m, rep));
    }
    rep->bad = m.bad;
    for (const ShardRecord& r : m.shards) rep->bad.insert(rep->bad.end(), r.bad.begin(), r.bad.end());
    rep->seconds = now_seconds() - t0;
    return Status::Ok();
  } catch (const std::exception& e) {
    return make_status(StatusCode::kIoError, "token dataset %s: %s", o.out_dir.c_str(), e.what());
  }
}

}  // namespace dtrt
