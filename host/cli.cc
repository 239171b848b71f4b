// The one place that compiles CLI11 (host/cli.h says why).
#include "host/cli.h"

#include <sys/stat.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>

#include "host/output_file.h"
#include "runtime/core/parallel.h"

namespace dtrt {

namespace {
const char kExitLine[] = "Exit status: 0 done, 1 failed (the reason on stderr), 2 bad command line.";
}  // namespace

const CliOpt& CliOpt::required() const {
  opt_->required();
  return *this;
}
const CliOpt& CliOpt::excludes(const CliOpt& other) const {
  opt_->excludes(other.opt_);
  return *this;
}
const CliOpt& CliOpt::needs(const CliOpt& other) const {
  opt_->needs(other.opt_);
  return *this;
}
bool CliOpt::given() const { return opt_ && opt_->count() > 0; }

Cli::Cli(const char* tool, const char* about) : tool_(tool), app_(std::make_unique<CLI::App>(about, tool)) {
  app_->option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);  // the last one given counts
  app_->set_help_flag("-h,--help", "print this help and exit");
  const std::string name = tool;
  app_->set_version_flag("--version", [name]() { return version_text(name.c_str()); },
                         "print the version, the git commit and the kernel sets, and exit");
  app_->get_formatter()->column_width(34);
  app_->footer(kExitLine);
}

Cli::~Cli() = default;

CliOpt Cli::out(std::string* path, const char* what, const char* help) {
  output_paths_.push_back(path);
  return CliOpt(app_->add_option("-o,--out", *path, help)->type_name(what));
}

CliOpt Cli::model(std::string* path, const char* help) {
  input_paths_.push_back(path);
  return CliOpt(app_->add_option("--model", *path, help)->type_name("FILE.dtm"));
}

CliOpt Cli::rig(std::string* path, bool needed, const char* help) {
  CLI::Option* o = app_->add_option("--rig", *path, help)->type_name("FILE.json");
  if (!path->empty()) o->default_str(*path);
  if (needed) rig_ = path;
  input_paths_.push_back(path);
  return CliOpt(o);
}

CliOpt Cli::inputs(std::string* path, const char* help) {
  input_paths_.push_back(path);
  return CliOpt(app_->add_option("--inputs", *path, help)->type_name("FILE.safetensors"));
}

CliOpt Cli::threads(int* n, int lo, const char* help) { return number("--threads", n, lo, kMaxWorkers, help); }

CliOpt Cli::kernels(std::string* name, const char* help) { return kernel_set("--kernels", name, help); }

CliOpt Cli::kernel_set(const char* names, std::string* name, const char* help) {
  // Every set's name (runtime/kernels/dispatch.h), full or after the dash; whether this
  // build and CPU run it is the runtime's answer (select_kernels fails, nothing falls back).
  return choice(names, name,
                {"auto", "scalar", "avx2", "avx512", "neon", "dotprod", "i8mm", "bf16", "x86-avx2", "x86-avx512",
                 "arm-neon", "arm-dotprod", "arm-i8mm", "arm-bf16"},
                help);
}

CliOpt Cli::json(std::string* path, const char* help) {
  output_paths_.push_back(path);
  return CliOpt(app_->add_option("--json", *path, help)->type_name("FILE.json"));
}

CliOpt Cli::text(const char* names, std::string* out, const char* what, const char* help) {
  CLI::Option* o = app_->add_option(names, *out, help)->type_name(what);
  if (!out->empty()) o->default_str(*out);
  return CliOpt(o);
}

CliOpt Cli::texts(const char* names, std::vector<std::string>* out, const char* what, const char* help) {
  return CliOpt(app_->add_option(names, *out, help)
                    ->type_name(what)
                    ->allow_extra_args(false)
                    ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll));
}

CliOpt Cli::list(const char* names, std::vector<std::string>* out, const char* what, const char* help) {
  return CliOpt(app_->add_option(names, *out, help)
                    ->type_name(what)
                    ->delimiter(',')
                    ->allow_extra_args(false)
                    ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll));
}

CliOpt Cli::flag(const char* names, bool* out, const char* help) { return CliOpt(app_->add_flag(names, *out, help)); }

CliOpt Cli::choice(const char* names, std::string* out, std::initializer_list<const char*> allowed,
                   const char* help) {
  std::vector<std::string> names_ok(allowed.begin(), allowed.end());
  std::string shown;
  for (const std::string& a : names_ok) shown += (shown.empty() ? "" : "|") + a;
  CLI::Validator member = CLI::IsMember(names_ok);
  member.description("");  // the type name already lists them
  CLI::Option* o = app_->add_option(names, *out, help)->check(member)->type_name(shown);
  if (!out->empty()) o->default_str(*out);
  return CliOpt(o);
}

CliOpt Cli::positional(const char* name, std::string* out, const char* help) {
  input_paths_.push_back(out);
  return CliOpt(app_->add_option(name, *out, help));
}

CliOpt Cli::input_file(const char* names, std::string* path, const char* what, const char* help) {
  input_paths_.push_back(path);
  return text(names, path, what, help);
}

CliOpt Cli::input_files(const char* names, std::vector<std::string>* paths, const char* what, const char* help) {
  input_lists_.push_back(paths);
  return texts(names, paths, what, help);
}

CliOpt Cli::input_list(const char* names, std::vector<std::string>* paths, const char* what, const char* help) {
  input_lists_.push_back(paths);
  return list(names, paths, what, help);
}

CliOpt Cli::output_file(const char* names, std::string* path, const char* what, const char* help) {
  output_paths_.push_back(path);
  return text(names, path, what, help);
}

int Cli::refuse_overwritten_inputs() const {
  std::vector<std::string> inputs;
  for (const std::string* p : input_paths_) inputs.push_back(*p);
  for (const std::vector<std::string>* l : input_lists_) inputs.insert(inputs.end(), l->begin(), l->end());
  for (size_t i = 0; i < output_paths_.size(); ++i) {
    std::vector<std::string> others = inputs;  // the inputs, and the outputs before this one
    for (size_t j = 0; j < i; ++j) others.push_back(*output_paths_[j]);
    const Status st = refuse_output_over_inputs(*output_paths_[i], others);
    if (!st.ok()) {
      std::fprintf(stderr, "%s: %s\n", tool_.c_str(), st.message);
      return kExitUsage;
    }
  }
  return kCliContinue;
}

CliOpt Cli::size(const char* names, uint32_t* w, uint32_t* h, uint32_t min_w, uint32_t min_h, uint32_t max,
                 const char* help) {
  const std::string def = *w ? std::to_string(*w) + "x" + std::to_string(*h) : "";
  return add_parsed(names, help, "WxH", def, [=](const std::string& s, char* why, size_t n) {
    return parse_size(s.c_str(), min_w, min_h, max, w, h, why, n);
  });
}

CliOpt Cli::mask(const char* names, uint32_t* out, uint32_t hi, const char* help) {
  char def[16] = "all";
  if (*out <= hi) std::snprintf(def, sizeof def, "0x%x", *out);
  return add_parsed(names, help, "MASK", def, [out, hi](const std::string& s, char* why, size_t n) {
    uint64_t v = 0;
    if (!parse_mask(s.c_str(), hi, &v, why, n)) return false;
    *out = static_cast<uint32_t>(v);
    return true;
  });
}

CliOpt Cli::add_parsed(const char* names, const char* help, const std::string& type, const std::string& def,
                       Setter set) {
  const std::string label = names;
  auto fn = [set, label](const std::string& s) {
    char why[96];
    if (!set(s, why, sizeof why)) throw CLI::ValidationError(label, "'" + s + "': " + why);
  };
  CLI::Option* o = app_->add_option_function<std::string>(names, fn, help);
  o->type_name(type);
  if (!def.empty()) o->default_str(def);
  return CliOpt(o);
}

std::string Cli::show_real(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

void Cli::keep_unknown(std::vector<std::string>* rest) {
  rest_ = rest;
  app_->allow_extras();
}

void Cli::footer(const char* text) {
  app_->footer(std::string(text) + "\n" + kExitLine);
}

int Cli::parse(int argc, char** argv) {
  try {
    app_->parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app_->exit(e);  // --help, --version: stdout, 0
    std::fprintf(stderr, "%s: %s\nrun '%s --help' for the options\n", tool_.c_str(), e.what(), tool_.c_str());
    return kExitUsage;
  }
  if (rig_ && rig_->empty()) return no_rig();
  if (const int rc = refuse_overwritten_inputs(); rc != kCliContinue) return rc;
  if (rest_) *rest_ = app_->remaining();
  return kCliContinue;
}

int Cli::no_rig() const {
  std::fprintf(stderr, "%s: give --rig FILE.json: no installed rigs were found near this program (and "
               "DRIVETOK_DATA is not set)\n", tool_.c_str());
  return kExitUsage;
}

namespace {

bool is_dir(const std::string& p) {
  struct stat st;
  return ::stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

std::string exe_dir() {
  char buf[4096];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) return "";
  std::string p(buf, static_cast<size_t>(n));
  return p.substr(0, p.rfind('/'));
}

}  // namespace

std::string data_dir() {
  if (const char* env = std::getenv("DRIVETOK_DATA"))
    if (*env) return env;
  std::string dir = exe_dir();
  for (int up = 0; up < 5 && !dir.empty(); ++up) {
    for (const char* sub : {"/share/drivetok", "/firmware"})
      if (is_dir(dir + sub + "/rigs")) return dir + sub;
    dir = dir.substr(0, dir.rfind('/'));
  }
  return "";
}

std::string default_rig_path() {
  const std::string d = data_dir();
  return d.empty() ? "" : d + "/rigs/nuscenes6.json";
}

}  // namespace dtrt
