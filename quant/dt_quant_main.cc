// dt-quant: a safetensors checkpoint → a runtime model file (.dtm).
//   dt-quant --precision fp32 [--preset NAME] [--map NAMES.txt] in.safetensors -o model.dtm
// int8 and bf16 come with the quantisation issue; the file format already carries them.
#include <cstdio>
#include <cstring>
#include <string>

#include "quant/convert.h"

using namespace dtrt;

namespace {
int usage() {
  std::fprintf(stderr,
               "usage: dt-quant --precision fp32 [--preset tiny|ecu|paper] [--map NAMES.txt] in.safetensors -o "
               "model.dtm\n");
  return 2;
}
int fail(const Status& st) {
  std::fprintf(stderr, "dt-quant: %s\n", st.message);
  return 1;
}
}  // namespace

int main(int argc, char** argv) {
  std::string precision = "fp32", preset, map_path, in, out;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&](std::string* v) { return i + 1 < argc ? (*v = argv[++i], true) : false; };
    if (a == "--precision") { if (!next(&precision)) return usage(); }
    else if (a == "--preset") { if (!next(&preset)) return usage(); }
    else if (a == "--map") { if (!next(&map_path)) return usage(); }
    else if (a == "-o") { if (!next(&out)) return usage(); }
    else if (!a.empty() && a[0] == '-') return usage();
    else in = a;
  }
  if (in.empty() || out.empty()) return usage();
  if (precision != "fp32") {
    std::fprintf(stderr, "dt-quant: precision '%s' is not implemented yet (fp32 only)\n", precision.c_str());
    return 2;
  }
  SafetensorsFile st;
  Status s = st.open(in);
  if (!s.ok()) return fail(s);
  ModelConfig cfg;
  if (!(s = config_for_checkpoint(st, preset, &cfg)).ok()) return fail(s);
  std::map<std::string, std::string> names;
  if (!map_path.empty() && !(s = load_name_map(map_path, &names)).ok()) return fail(s);
  std::vector<ModelTensor> tensors;
  ConvertReport report;
  if (!(s = convert_fp32(st, cfg, names, &tensors, &report)).ok()) return fail(s);
  for (const std::string& n : report.ignored) std::fprintf(stderr, "dt-quant: note: ignoring unused tensor '%s'\n", n.c_str());
  if (!(s = write_model_file(out, cfg, tensors)).ok()) return fail(s);
  size_t bytes = 0;
  for (const ModelTensor& t : tensors) bytes += t.data.size();
  std::printf("dt-quant: wrote %s (%s preset, fp32, %zu tensors, %.2f MB of weights)\n", out.c_str(), cfg.preset,
              tensors.size(), static_cast<double>(bytes) / 1e6);
  return 0;
}
