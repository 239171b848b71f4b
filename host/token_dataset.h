// A token dataset: a nuScenes-layout dataset tokenised into shards of N samples
// (host/token_shard.h) with a manifest that makes a run resumable and idempotent
// (docs/datasets.md "Token datasets"):
//
//   OUT/manifest.json               what the run is (dataset order, model, dtype, shard size)
//                                   and every finished shard (file, bytes, SHA-256, samples,
//                                   bad samples); rewritten whole after each shard
//   OUT/shard_NNNNNN.safetensors    shard k = samples [k·N, (k+1)·N) of the dataset order
//
// Every file is written whole (host/output_file.h: a temporary file, fsync, rename), the
// shard before the manifest that lists it, so after a crash at any point the manifest lists
// only complete shards; a shard written but not yet listed is simply made again. A re-run
// checks that OUT holds the same run (else an error: a different model or dtype would mix
// tokens), removes temporary files a killed run left, skips every listed shard whose file
// still has its size and SHA-256, and makes the rest. The same inputs give the same bytes.
// Host code; a library API (dt-tokenize-dataset --shard-size runs it).
#pragma once
#include <csignal>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "host/dataset_tokenizer.h"
#include "host/nuscenes_dataset.h"

namespace dtrt {

constexpr const char* kTokenDatasetFormat = "drivetok-token-dataset 1";

struct ShardRecord {
  uint32_t index = 0;
  std::string file, sha256;  // file "" when every sample of the shard was bad
  uint64_t bytes = 0;
  std::vector<std::string> samples;    // sample ids in the shard, in order
  std::vector<NuScenesBadSample> bad;  // its samples that could not be tokenised
};

struct TokenManifest {
  std::string format = kTokenDatasetFormat;
  std::string dataset, version_dir, model_sha256, precision, dtype, plan_sha256;
  uint32_t shard_size = 0, n_shards = 0;
  uint64_t n_samples = 0;
  std::vector<std::string> cameras;
  std::vector<NuScenesBadSample> bad;  // samples the tables already made unusable
  std::vector<ShardRecord> shards;     // finished, by index
};

std::string manifest_to_json(const TokenManifest& m);
// kInvalidArgument naming the field for a manifest that is not one.
Status parse_manifest(const std::string& text, TokenManifest* out);

struct TokenDatasetOptions {
  std::string out_dir;
  uint32_t shard_size = 64;
  DType dtype = DType::kF32;
  const volatile std::sig_atomic_t* stop = nullptr;  // non-zero: stop before the next sample (that shard is not written)
  std::function<void(const ShardRecord&, bool skipped)> on_shard;  // progress: each shard made or skipped
};

struct TokenDatasetReport {
  uint32_t shards = 0, skipped = 0, written = 0;  // planned, already finished, written now
  uint64_t samples_written = 0;
  std::vector<NuScenesBadSample> bad;  // every bad sample of the dataset so far (tables and shards)
  bool interrupted = false;
  double seconds = 0;
};

Status tokenize_to_shards(const NuScenesIndex& dataset, DatasetTokenizer* tok, const TokenDatasetOptions& opts,
                          TokenDatasetReport* report);

// The pieces tokenize_to_shards is made of, for a runner that makes shards in several
// processes (python/drivetok/batch.py): the manifest has one writer, which opens the run and
// records each shard a worker reports; workers only make shard files. The files are the same
// bytes whichever process makes them, and the manifest lists shards by index, so the finished
// directory equals a single-process run's.
//
// Creates opts.out_dir, refuses a manifest of another run, keeps the listed shards whose
// files still check out, removes temporaries a killed run left and writes the manifest.
// model_sha256 (hex) and precision ("fp32", …) name the model.
Status open_token_dataset(const NuScenesIndex& dataset, const std::string& model_sha256, const std::string& precision,
                          const TokenDatasetOptions& opts, TokenManifest* manifest);
// Tokenises shard k (JPEG decoding of the next sample overlaps the tokenizer, one sample
// ahead) and writes its file whole (not the manifest); *record is what to list.
// *interrupted: opts.stop was set, nothing written.
Status make_token_shard(const NuScenesIndex& dataset, DatasetTokenizer* tok, const TokenDatasetOptions& opts, uint32_t k,
                        ShardRecord* record, bool* interrupted);
// Lists `record` in the manifest (once per index, in index order) and rewrites it whole.
Status record_token_shard(const std::string& out_dir, const ShardRecord& record, TokenManifest* manifest);
const ShardRecord* find_token_shard(const TokenManifest& m, uint32_t k);  // null: not finished
// Removes the hidden temporaries of killed writers (".shard_….tmp.…"); call it only while no
// process writes into dir.
void remove_stale_temporaries(const std::string& dir);

}  // namespace dtrt
