// How every tool reads its command line: CLI11 (Debian's libcli11-dev) behind one small
// interface, so that flag names, help layout, --version, the number rules and the exit
// codes are the same in every tool, and CLI11's templates are compiled once (host/cli.cc).
//
//   int main(int argc, char** argv) {
//     Cli cli("dt-run", "Runs the tokenizer on an input frame set and writes every stage.");
//     std::string model, rig = default_rig_path(), in, out;
//     cli.model(&model);  cli.rig(&rig);  cli.inputs(&in);  cli.out(&out, "STAGES.safetensors");
//     if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
//     …
//
// The shared flags (one name and one meaning in every tool):
//   -o, --out FILE   what the tool writes     --model FILE   a runtime model file (.dtm)
//   --rig FILE       the camera rig (default: the installed nuscenes6 rig, see data_dir())
//   --inputs FILE    an input frame set       --threads N    worker threads
//   --kernels NAME   kernel set (auto, scalar, avx2, avx512, neon, dotprod, i8mm, bf16; or the
//                    full name: x86-avx2, arm-dotprod, …)
//   --json FILE      a machine-readable report
// Numbers go through host/parse_number.h: full string, in range, integer or real as the
// destination's type says; the help shows the range and the default.
//
// Exit codes: 0 done (also after --help and --version, which print to stdout); 1 the work
// failed (the tool prints "tool: message" to stderr); 2 the command line is wrong (the
// message and a pointer to --help on stderr).
#pragma once
#include <cstdint>
#include <functional>
#include <initializer_list>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "host/parse_number.h"

namespace CLI {
class App;
class Option;
}  // namespace CLI

namespace dtrt {

constexpr int kExitOk = 0, kExitError = 1, kExitUsage = 2;
constexpr int kCliContinue = -1;  // parse(): go on with the work

// One option, for the rules between options.
class CliOpt {
 public:
  explicit CliOpt(CLI::Option* o = nullptr) : opt_(o) {}
  const CliOpt& required() const;  // must be given
  const CliOpt& excludes(const CliOpt& other) const;
  const CliOpt& needs(const CliOpt& other) const;
  bool given() const;               // after parse(): on the command line
 private:
  CLI::Option* opt_;
};

class Cli {
 public:
  Cli(const char* tool, const char* about);
  ~Cli();
  Cli(const Cli&) = delete;
  Cli& operator=(const Cli&) = delete;

  // --- The shared flags ---
  CliOpt out(std::string* path, const char* what = "FILE", const char* help = "output file");
  CliOpt model(std::string* path, const char* help = "runtime model file (.dtm)");
  // needed: parse() fails when no --rig is given and no default was found (see data_dir()).
  CliOpt rig(std::string* path, bool needed = true, const char* help = "camera rig (JSON)");
  CliOpt inputs(std::string* path, const char* help = "input frame set: safetensors holding f32 'images' [n_cams, 3, H, W]");
  CliOpt threads(int* n, int lo = 1, const char* help = "worker threads");
  CliOpt kernels(std::string* name, const char* help = "kernel set (auto: the best this CPU runs)");
  // Another option that takes a kernel set's name, as --kernels does (drivetok --preprocess).
  CliOpt kernel_set(const char* names, std::string* name, const char* help);
  CliOpt json(std::string* path, const char* help = "write a JSON report to FILE");

  // --- Anything else ---
  CliOpt text(const char* names, std::string* out, const char* what, const char* help);
  CliOpt texts(const char* names, std::vector<std::string>* out, const char* what, const char* help);  // repeatable
  CliOpt list(const char* names, std::vector<std::string>* out, const char* what, const char* help);   // A,B,C or repeated
  CliOpt flag(const char* names, bool* out, const char* help);
  CliOpt choice(const char* names, std::string* out, std::initializer_list<const char*> allowed, const char* help);
  CliOpt positional(const char* name, std::string* out, const char* help);  // an input file
  // A text option that names a file the tool reads (inputs) or writes (outputs). parse()
  // refuses an output that is the same file as an input (host/output_file.h
  // refuse_output_over_inputs) or as another output: kExitUsage, before any work. The shared
  // flags have their role already: -o/--out and --json write, --model, --rig, --inputs and
  // positionals read.
  CliOpt input_file(const char* names, std::string* path, const char* what, const char* help);
  CliOpt input_files(const char* names, std::vector<std::string>* paths, const char* what, const char* help);
  CliOpt input_list(const char* names, std::vector<std::string>* paths, const char* what, const char* help);  // A,B,C
  CliOpt output_file(const char* names, std::string* path, const char* what, const char* help);
  // An integer or real option in [lo, hi] (the destination's type decides which).
  template <class T>
  CliOpt number(const char* names, T* out, T lo, T hi, const char* help) {
    static_assert(std::is_arithmetic<T>::value, "Cli::number: a number type");
    const std::string range = "[" + show(lo) + ", " + show(hi) + "]";
    return add_parsed(names, help, range.size() < 24 ? "N in " + range : "N", show(*out),
                      [out, lo, hi](const std::string& s, char* why, size_t n) {
                        return parse_number(s.c_str(), lo, hi, out, why, n);
                      });
  }
  // A bit mask in [0, hi], decimal or 0x hex (host/parse_number.h parse_mask). The help
  // shows the default in hex, or "all" when it has bits above hi (e.g. 0xffffffff).
  CliOpt mask(const char* names, uint32_t* out, uint32_t hi, const char* help);
  // "WxH" with w in [min_w, max], h in [min_h, max] (host/parse_number.h parse_size).
  CliOpt size(const char* names, uint32_t* w, uint32_t* h, uint32_t min_w, uint32_t min_h, uint32_t max,
              const char* help);
  // Arguments the tool does not know are kept here instead of failing (dt-bench-micro
  // hands them to Google Benchmark).
  void keep_unknown(std::vector<std::string>* rest);
  void footer(const char* text);  // printed after the option list of --help

  // kCliContinue, or the exit code to return (0 after --help / --version, 2 on a usage error).
  int parse(int argc, char** argv);
  // For a rig registered with needed = false that turns out to be needed: prints why and
  // returns kExitUsage.
  int no_rig() const;
  const char* tool() const { return tool_.c_str(); }

 private:
  // An option whose text `set` converts (false: why[] says what was expected).
  using Setter = std::function<bool(const std::string&, char* why, size_t why_bytes)>;
  CliOpt add_parsed(const char* names, const char* help, const std::string& type, const std::string& def, Setter set);
  static std::string show_real(double v);  // shortest %g form
  template <class T>
  static std::string show(T v) {
    if constexpr (std::is_floating_point<T>::value) return show_real(static_cast<double>(v));
    else return std::to_string(v);
  }

  std::string tool_;
  std::unique_ptr<CLI::App> app_;
  std::vector<std::string>* rest_ = nullptr;
  std::string* rig_ = nullptr;  // checked by parse() when needed
  std::vector<const std::string*> input_paths_, output_paths_;
  std::vector<const std::vector<std::string>*> input_lists_;
  int refuse_overwritten_inputs() const;  // kCliContinue or kExitUsage
};

// "dt-quant 0.1.0 (DriveTok-RT, git 1a2b3c4d5e6f)\nkernel sets ...": what --version prints.
std::string version_text(const char* tool);

// The data directory (rigs/ inside): $DRIVETOK_DATA if set; else, going up from the
// executable's own folder (/proc/self/exe), the first <dir>/share/drivetok (an install:
// <prefix>/bin/TOOL beside <prefix>/share/drivetok) or <dir>/firmware (the build tree:
// <checkout>/build/…/TOOL) that holds rigs/. Never the working directory. "" if none.
std::string data_dir();
// data_dir()/rigs/nuscenes6.json, or "" when there is no data directory.
std::string default_rig_path();

}  // namespace dtrt
