// dt-tokenize-dataset: tokenises a nuScenes-layout dataset sample by sample into one .dtt
// per sample, each with its provenance, or into a sharded token dataset (docs/datasets.md):
//   OUT/<sample token>.dtt         version 3: tokens, sample token, per-camera names and
//                                  capture times, camera_valid, model and rig SHA-256, precision
//   OUT/rigs/<rig sha256>.json     every rig the tokens were made with (its hash is its name)
//   with --shard-size N: OUT/shard_NNNNNN.safetensors (N samples each, --dtype f32|bf16|int8)
//   and OUT/manifest.json; a re-run skips the finished shards (host/token_dataset.h)
//   dt-tokenize-dataset --dataset ROOT --model M.dtm -o OUT [--rig R] [--table-dir v1.0-NAME]
//                       [--threads N] [--kernels K] [--json REPORT] [--check] [--limit N]
//                       [--shard-size N [--dtype f32|bf16|int8]]
// --rig gives the camera order only (the model rig's names, default nuscenes6.json); each
// sample's calibration comes from the dataset. A sample that cannot be used (a camera
// without a key frame, a bad quaternion, an image missing or not a JPEG) is skipped and
// listed (stderr and the report), the rest are tokenised. --check reads and preprocesses
// every sample without tokenising or writing tokens.
// Exit: 0 done (also with skipped samples), 1 an error (a missing table, a bad model),
// 2 usage, 3 no sample could be tokenised, 4 interrupted by SIGINT/SIGTERM (sharded: run
// again to resume).
#include <sys/stat.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <set>
#include <string>
#include <vector>

#include "host/cli.h"
#include "host/dataset_tokenizer.h"
#include "host/json.h"
#include "host/output_file.h"
#include "host/provenance.h"
#include "host/rig_file.h"
#include "host/token_dataset.h"
#include "host/token_file.h"
#include "host/token_shard.h"

using namespace dtrt;

namespace {

constexpr int kExitNothing = 3, kExitInterrupted = 4;

volatile std::sig_atomic_t g_stop = 0;
void on_stop(int) { g_stop = 1; }

// SIGINT/SIGTERM ask the run to stop before its next sample (no SA_RESTART: a blocking
// call returns).
void install_stop_handlers() {
  struct sigaction sa;
  std::memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_stop;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

struct Args {
  std::string dataset, model, out, rig = default_rig_path(), table_dir, json, kernels = "auto", dtype = "f32";
  int threads = 1;
  uint32_t limit = 0, shard_size = 0;
  bool check = false;
};

struct Done {
  std::string token, scene, file;
};

struct Run {
  NuScenesIndex index;
  std::vector<Done> done;
  std::vector<NuScenesBadSample> bad;  // the index's, then those that failed to load
  std::set<std::string> rigs_written;
  double seconds = 0;
};

int fail(const Status& s) {
  std::fprintf(stderr, "dt-tokenize-dataset: %s\n", s.message);
  return kExitError;
}

bool make_dir(const std::string& p) { return ::mkdir(p.c_str(), 0755) == 0 || errno == EEXIST; }

// OUT/rigs/<hash>.json holds exactly the text the hash is taken over.
Status write_rig_once(const Args& a, const SampleTokens& t, Run* run) {
  const std::string hash = sha256_text(t.provenance.rig_sha256);
  if (!run->rigs_written.insert(hash).second) return Status::Ok();
  return write_whole_file(a.out + "/rigs/" + hash + ".json", rig_to_json(t.rig));
}

Status one_sample(const Args& a, DatasetTokenizer* tok, size_t i, Run* run) {
  const NuScenesSample& s = run->index.samples[i];
  if (a.check) {
    Rig rig;
    DTRT_RETURN_IF_ERROR(tok->load(run->index, i, &rig));
    run->done.push_back({s.token, s.scene_name, ""});
    return Status::Ok();
  }
  SampleTokens t;
  DTRT_RETURN_IF_ERROR(tok->tokenize(run->index, i, &t));
  if (!t.header.frame_ok)
    std::fprintf(stderr, "dt-tokenize-dataset: sample %s: non-finite tokens, written with frame_ok = 0\n", s.token.c_str());
  const std::string file = s.token + ".dtt";
  DTRT_RETURN_IF_ERROR(write_rig_once(a, t, run));
  DTRT_RETURN_IF_ERROR(write_token_file(a.out + "/" + file, t.header, t.tokens.data(), &t.provenance));
  run->done.push_back({s.token, s.scene_name, file});
  return Status::Ok();
}

void write_report(const Args& a, const DatasetTokenizer& tok, const Run& run) {
  JsonWriter j;
  j.begin_object().field("dataset", a.dataset).field("version_dir", run.index.version_dir);
  j.field("model", a.model).field("model_sha256", sha256_text(tok.model_sha256()));
  j.field("precision", model_precision_name(static_cast<uint32_t>(tok.precision())));
  j.field("check_only", a.check).field("seconds", run.seconds).field("rig_inits", tok.rig_changes());
  j.key("samples").begin_array();
  for (const Done& d : run.done) j.begin_object().field("token", d.token).field("scene", d.scene).field("file", d.file).end_object();
  j.end_array().key("bad").begin_array();
  for (const NuScenesBadSample& b : run.bad) j.begin_object().field("token", b.token).field("error", b.error).end_object();
  j.end_array().end_object();
  const Status s = write_whole_file(a.json, j.text() + "\n");
  if (!s.ok()) std::fprintf(stderr, "dt-tokenize-dataset: %s\n", s.message);
}

// --shard-size: the samples into shards with a manifest; a re-run resumes.
int run_shards(const Args& a, DatasetTokenizer* tok, NuScenesIndex* index) {
  if (a.limit && a.limit < index->samples.size()) index->samples.resize(a.limit);
  TokenDatasetOptions o;
  o.out_dir = a.out, o.shard_size = a.shard_size, o.stop = &g_stop;
  parse_shard_dtype(a.dtype, &o.dtype);
  o.on_shard = [](const ShardRecord& r, bool skipped) {
    if (skipped) std::printf("dt-tokenize-dataset: shard %u: finished before, skipped\n", r.index);
    else std::printf("dt-tokenize-dataset: shard %u: %zu samples, %zu bad -> %s\n", r.index, r.samples.size(),
                     r.bad.size(), r.file.empty() ? "(no file)" : r.file.c_str());
    std::fflush(stdout);
  };
  TokenDatasetReport rep;
  const Status s = tokenize_to_shards(*index, tok, o, &rep);
  if (!s.ok()) return fail(s);
  for (const NuScenesBadSample& b : rep.bad)
    std::fprintf(stderr, "dt-tokenize-dataset: skipped sample %s: %s\n", b.token.c_str(), b.error.c_str());
  std::printf("dt-tokenize-dataset: %u shards: %u written (%llu samples), %u finished before, %zu bad samples, "
              "%.2f s%s -> %s/manifest.json\n", rep.shards, rep.written,
              static_cast<unsigned long long>(rep.samples_written), rep.skipped, rep.bad.size(), rep.seconds,
              rep.interrupted ? ", interrupted: run again to resume" : "", a.out.c_str());
  if (rep.interrupted) return kExitInterrupted;
  return rep.bad.size() >= index->samples.size() + index->bad.size() ? kExitNothing : kExitOk;
}

int parse_args(int argc, char** argv, Args* a) {
  Cli cli("dt-tokenize-dataset", "Tokenises a nuScenes-layout dataset sample by sample into .dtt files with "
                                 "provenance (docs/datasets.md).");
  cli.text("--dataset", &a->dataset, "ROOT", "dataset root (v1.0-*/ tables, samples/CAM_*/ images)").required();
  cli.model(&a->model).required();
  const CliOpt out = cli.out(&a->out, "DIR", "output directory: DIR/<sample token>.dtt, DIR/rigs/<sha256>.json");
  cli.rig(&a->rig, true, "camera order: the model rig's camera names (calibration comes from the dataset)");
  cli.text("--table-dir", &a->table_dir, "NAME", "table directory under ROOT (default: the one v1.0-*)");
  cli.threads(&a->threads);
  cli.kernels(&a->kernels);
  const CliOpt json = cli.json(&a->json, "write a JSON report (per-sample mode; with --shard-size the manifest is it)");
  const CliOpt check = cli.flag("--check", &a->check, "read and preprocess every sample; tokenise and write nothing");
  cli.number("--limit", &a->limit, 0u, 100000000u, "at most N samples (0: all)");
  const CliOpt shards = cli.number("--shard-size", &a->shard_size, 1u, 1000000u,
                                   "write a token dataset: shards of N samples and a manifest (resumable)");
  const CliOpt dtype = cli.choice("--dtype", &a->dtype, {"f32", "bf16", "int8"}, "tokens in the shards");
  out.excludes(check);
  shards.excludes(check);
  dtype.needs(shards);
  json.excludes(shards);
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  if (a->out.empty() && !a->check) {
    std::fprintf(stderr, "dt-tokenize-dataset: give -o DIR (or --check)\n");
    return kExitUsage;
  }
  return kCliContinue;
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  if (const int rc = parse_args(argc, argv, &a); rc != kCliContinue) return rc;
  Rig order;
  Status s = load_rig_file(a.rig, &order);
  if (!s.ok()) return fail(s);
  Run run;
  if (!(s = open_nuscenes(a.dataset, a.table_dir, rig_camera_names(order), &run.index)).ok()) return fail(s);
  DatasetTokenizerOptions o;
  o.threads = a.threads, o.kernels = a.kernels;
  DatasetTokenizer tok;
  if (!(s = tok.open(a.model, o)).ok()) return fail(s);
  install_stop_handlers();
  if (a.shard_size) return run_shards(a, &tok, &run.index);
  if (!a.check && (!make_dir(a.out) || !make_dir(a.out + "/rigs")))
    return fail(make_status(StatusCode::kIoError, "cannot create %s/rigs: %s", a.out.c_str(), std::strerror(errno)));
  run.bad = run.index.bad;
  const double t0 = now_seconds();
  const size_t n = a.limit ? std::min<size_t>(a.limit, run.index.samples.size()) : run.index.samples.size();
  for (size_t i = 0; i < n && !g_stop; ++i)
    if (!(s = one_sample(a, &tok, i, &run)).ok()) run.bad.push_back({run.index.samples[i].token, s.message});
  run.seconds = now_seconds() - t0;
  for (const NuScenesBadSample& b : run.bad)
    std::fprintf(stderr, "dt-tokenize-dataset: skipped sample %s: %s\n", b.token.c_str(), b.error.c_str());
  std::printf("dt-tokenize-dataset: %zu samples %s, %zu skipped, %.2f s (%.2f samples/s), %d rig init(s)%s%s\n",
              run.done.size(), a.check ? "read" : "tokenised", run.bad.size(), run.seconds,
              run.seconds > 0 ? static_cast<double>(run.done.size()) / run.seconds : 0.0, tok.rig_changes(),
              a.check ? "" : " -> ", a.check ? "" : a.out.c_str());
  if (!a.json.empty()) write_report(a, tok, run);
  if (g_stop) return kExitInterrupted;
  return run.done.empty() ? kExitNothing : kExitOk;
}
