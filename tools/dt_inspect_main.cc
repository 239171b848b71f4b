// dt-inspect: what is in a model file, and how the runtime would lay out its arena.
//   dt-inspect --model MODEL.dtm [--plan] [--buffers]  config, tensor table, sizes (and the plan)
//   dt-inspect --model CHECKPOINT.safetensors           its __metadata__["config"], validated
//   dt-inspect --preset tiny|ecu|paper --plan          the plan of a preset, no file needed
//   dt-inspect --plan-all                               arena, lower bound and ratio of every preset (--mode full: full mode)
//   dt-inspect --preset NAME --weights-md               the weight list as a markdown table
//   dt-inspect --tokens FILE.dtt                        a token file's header and provenance (version 3)
//   dt-inspect --model MODEL.dtm also prints the file's SHA-256 and precision, as token files record them
#include <cstdio>
#include <cstring>
#include <string>

#include "host/cli.h"
#include "host/config_json.h"
#include "host/host_runtime.h"
#include "host/provenance.h"
#include "host/safetensors.h"
#include "host/seeded_init.h"
#include "host/token_file.h"
#include "quant/convert.h"
#include "runtime/graph/pipeline.h"

using namespace dtrt;

namespace {

void print_config(const ModelConfig& c) {
  std::printf("config: preset %s\n", c.preset);
  std::printf("  input        %u cams x 3 x %u x %u\n", c.n_cams, c.img_h, c.img_w);
  std::printf("  vit          d=%u depth=%u heads=%u mlp=%u patch=%u out_idx=[%u %u %u]\n", c.vit_dim, c.vit_depth,
              c.vit_heads, c.vit_mlp, c.vit_patch, c.vit_out_idx[0], c.vit_out_idx[1], c.vit_out_idx[2]);
  if (cfg_dinov3(c))
    std::printf("  encoder      DINOv3: CLS + %u registers, RoPE theta %g, LayerScale, LayerNorm eps %g\n", c.vit_registers,
                static_cast<double>(c.vit_rope_theta), static_cast<double>(c.vit_ln_eps));
  else
    std::printf("  encoder      learned position table (timm ViT): CLS, LayerNorm eps %g\n",
                static_cast<double>(c.vit_ln_eps));
  for (uint32_t l = 0; l < kFpnLevels; ++l) {
    uint32_t h, w;
    fpn_level_shape(c, l, &h, &w);
    std::printf("  fpn level %u  %u x %u x %u\n", l, h, w, c.c_bev);
  }
  std::printf("  bev          %u x %u x %u, %u layers, ffn %u\n", c.bev_h, c.bev_w, c.c_bev, c.enc_layers, c.ffn_dim);
  std::printf("  self-attn    %u heads, %u points; cross-attn %u heads, %u levels, %u points, %u z anchors\n",
              c.sa_heads, c.sa_points, c.ca_heads, c.ca_levels, c.ca_points, c.z_anchors);
  std::printf("  tokens       32 x 32 x %u (patch %u)\n", c.c_tok, c.tok_patch);
  if (c.dec_blocks > 0) {
    std::printf("  decoder      %u blocks, dim %u, %u heads\n", c.dec_blocks, c.dec_dim, c.dec_heads);
    std::printf("  view heads   levels [%u %u %u %u], fuse %u, up [%u %u %u]\n", c.head_levels[0], c.head_levels[1],
                c.head_levels[2], c.head_levels[3], c.head_fuse, c.head_up[0], c.head_up[1], c.head_up[2]);
    std::printf("  occ head     plane %u ch, %u transposed-conv stage(s) to %u ch, %u 3D block(s)\n", c.occ_dim, c.occ_up,
                c.occ_vol_dim, c.occ_refine);
    std::printf("  occ grid     %u x %u x %u over [%g %g %g %g %g %g] m\n", c.occ_grid[0], c.occ_grid[1], c.occ_grid[2],
                static_cast<double>(c.occ_range[0]), static_cast<double>(c.occ_range[1]),
                static_cast<double>(c.occ_range[2]), static_cast<double>(c.occ_range[3]),
                static_cast<double>(c.occ_range[4]), static_cast<double>(c.occ_range[5]));
  }
  std::printf("  pc_range     [%g %g %g %g %g %g] m\n", static_cast<double>(c.pc_range[0]),
              static_cast<double>(c.pc_range[1]), static_cast<double>(c.pc_range[2]),
              static_cast<double>(c.pc_range[3]), static_cast<double>(c.pc_range[4]),
              static_cast<double>(c.pc_range[5]));
  // The same config as a checkpoint's __metadata__["config"] (docs/formats.md).
  std::printf("  json         %s\n", config_to_json(c).c_str());
}

// A checkpoint: its __metadata__["config"], read and validated as dt-quant reads it.
int print_checkpoint(const std::string& path) {
  SafetensorsFile st;
  Status s = st.open(path);
  ModelConfig c;
  if (s.ok()) s = config_for_checkpoint(st, "", &c);
  if (!s.ok()) {
    std::fprintf(stderr, "dt-inspect: %s: %s\n", path.c_str(), s.message);
    return kExitError;
  }
  std::printf("checkpoint: %s, %zu tensors, __metadata__[\"config\"]:\n", path.c_str(), st.tensors().size());
  print_config(c);
  return 0;
}

template <class Graph>
void print_buffers(const char* graph, const Graph& g) {
  std::printf("%s buffers:\n  %-28s %12s %12s %s\n", graph, "buffer", "offset", "bytes", "steps");
  for (int i = 0; i < g.buffer_count(); ++i) {
    const PlanBuffer& b = g.buffer_plan(i);
    if (b.bytes == 0) continue;
    std::printf("  %-28s %12zu %12zu %d..%d\n", g.buffer_name(i), b.offset, b.bytes, b.first, b.last);
  }
}

int print_plan(const ModelConfig& cfg, RunMode mode, bool buffers) {
  static Pipeline pipe;
  PipelineOptions opts;
  opts.mode = mode;
  Status s = pipe.plan(cfg, opts);
  if (!s.ok()) {
    std::fprintf(stderr, "dt-inspect: %s\n", s.message);
    return 1;
  }
  const PipelineSummary& p = pipe.summary();
  if (buffers) {
    print_buffers("tokenizer", pipe.tokenizer());
    if (mode == RunMode::kFull) print_buffers("decoder", pipe.decoder());
  }
  const size_t persistent = p.tokenizer_persistent + p.decoder_persistent;
  std::printf("plan %-6s planned %12zu B  lower bound %12zu B  ratio %.3f  persistent %10zu B  arena %12zu B (%.1f MiB)%s\n",
              cfg.preset, p.planned, p.lower_bound,
              static_cast<double>(p.planned + p.decoder_persistent) / static_cast<double>(p.lower_bound),
              persistent, p.arena_bytes, static_cast<double>(p.arena_bytes) / (1024.0 * 1024.0),
              mode == RunMode::kFull ? ", full mode" : "");
  return 0;
}

void print_provenance(const TokenProvenance& p, uint32_t valid) {
  std::printf("provenance: source %s, sample %s, clock %s\n", token_source_name(p.source), p.sample_id,
              token_clock_name(p.clock));
  std::printf("  model sha256 %s (%s)\n", sha256_text(p.model_sha256).c_str(), model_precision_name(p.precision));
  std::printf("  rig sha256   %s\n", sha256_text(p.rig_sha256).c_str());
  for (uint32_t c = 0; c < p.n_cams; ++c)
    std::printf("  camera %u %-20s %s timestamp_ns %llu\n", c, p.cams[c].name, (valid >> c) & 1u ? "valid  " : "invalid",
                static_cast<unsigned long long>(p.cams[c].timestamp_ns));
}

// A token file: the header, and the provenance of a version-3 file.
int print_tokens(const std::string& path) {
  TokenFileHeader h;
  TokenProvenance p;
  std::vector<uint8_t> data;
  const Status s = read_token_file(path, &h, &data, 0, &p);
  if (!s.ok()) {
    std::fprintf(stderr, "dt-inspect: %s\n", s.message);
    return kExitError;
  }
  std::printf("tokens: %s, version %u, %u x %u x %u %s (scale %g), frame %llu, captured %llu ns, camera_valid 0x%x, "
              "frame_ok %u\n", path.c_str(), h.version, h.grid_h, h.grid_w, h.channels,
              dtype_traits(static_cast<DType>(h.dtype)).name, static_cast<double>(h.scale),
              static_cast<unsigned long long>(h.frame_id), static_cast<unsigned long long>(h.capture_timestamp_ns),
              h.camera_valid, h.frame_ok);
  if (h.version >= kTokenProvenanceVersion) print_provenance(p, h.camera_valid);
  else std::printf("provenance: none (a version-%u file)\n", h.version);
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  Cli cli("dt-inspect", "What is in a model file, and how the runtime would lay out its arena.");
  std::string model_path, preset, tokens_path;
  std::string mode_name = "tokenize";
  bool plan = false, buffers = false, all = false, weights_md = false;
  const CliOpt by_model = cli.model(&model_path);
  const CliOpt by_preset = cli.choice("--preset", &preset, {"tiny", "ecu", "paper"}, "a preset instead of a model file");
  const CliOpt by_all = cli.flag("--plan-all", &all, "arena, lower bound and ratio of every preset");
  const CliOpt by_tokens = cli.input_file("--tokens", &tokens_path, "FILE.dtt", "a token file: header and provenance");
  cli.flag("--plan", &plan, "print the arena plan");
  cli.flag("--buffers", &buffers, "print the plan with every buffer");
  cli.flag("--weights-md", &weights_md, "with --preset: the weight list as a markdown table");
  cli.choice("--mode", &mode_name, {"tokenize", "full"}, "the run mode whose arena is planned");
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  if (by_model.given() + by_preset.given() + by_all.given() + by_tokens.given() != 1) {
    std::fprintf(stderr, "dt-inspect: give one of --model FILE.dtm, --preset NAME, --plan-all or --tokens FILE.dtt\n");
    return kExitUsage;
  }
  if (by_tokens.given()) return print_tokens(tokens_path);
  plan = plan || buffers;
  RunMode mode = RunMode::kTokenize;
  parse_run_mode(mode_name.c_str(), &mode);
  if (all) {
    for (const char* name : {"tiny", "ecu", "paper"}) {
      ModelConfig c;
      preset_config(name, &c);
      if (print_plan(c, mode, false) != 0) return 1;
    }
    return 0;
  }
  if (!preset.empty()) {
    ModelConfig c;
    preset_config(preset.c_str(), &c);
    if (weights_md) {
      std::printf("| name | shape |\n|---|---|\n");
      for (const NamedTensor& t : list_weights(c)) {
        std::string shape;
        for (int64_t d : t.shape) shape += (shape.empty() ? "" : ", ") + std::to_string(d);
        std::printf("| `%s` | [%s] |\n", t.name.c_str(), shape.c_str());
      }
      return 0;
    }
    print_config(c);
    return print_plan(c, mode, buffers);
  }
  const std::string ext = ".safetensors";
  if (model_path.size() > ext.size() && model_path.compare(model_path.size() - ext.size(), ext.size(), ext) == 0)
    return print_checkpoint(model_path);
  HostModel m;
  Status s = load_model(model_path, &m);
  if (!s.ok()) {
    std::fprintf(stderr, "dt-inspect: %s\n", s.message);
    return 1;
  }
  std::printf("file: %s, %zu bytes, format version %u, %u tensors, checksum ok\n", model_path.c_str(), m.file.size,
              m.file.header->version, m.file.n_tensors);
  uint8_t digest[32];
  model_file_sha256(m.file, digest);
  std::printf("sha256: %s, precision %s\n", sha256_text(digest).c_str(),
              model_precision_name(static_cast<uint32_t>(model_precision(m.file))));
  print_config(m.file.config);
  size_t total = 0;
  std::printf("tensors:\n");
  for (uint32_t i = 0; i < m.file.n_tensors; ++i) {
    const DtmTensor& t = m.file.table[i];
    std::string shape;
    for (uint32_t d = 0; d < t.ndim; ++d) shape += (d ? ", " : "") + std::to_string(t.shape[d]);
    std::printf("  %-78s %-5s [%s] %llu B\n", t.name, dtype_traits(static_cast<DType>(t.dtype)).name, shape.c_str(),
                static_cast<unsigned long long>(t.nbytes));
    total += t.nbytes;
  }
  std::printf("weights: %zu bytes (%.2f MiB)\n", total, static_cast<double>(total) / (1024.0 * 1024.0));
  TokenizerWeights w;
  if (!(s = bind_from_model(m.file, &w)).ok()) {
    std::fprintf(stderr, "dt-inspect: %s\n", s.message);
    return 1;
  }
  return plan ? print_plan(m.file.config, mode, buffers) : 0;
}
