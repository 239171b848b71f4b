// version_text (host/cli.h): the project version and git commit, fixed at build time in
// the generated dt_version.h (Makefile), and the kernel sets this build runs here.
#include <string>

#include "dt_version.h"  // DTRT_VERSION, DTRT_GIT: generated into $(BUILD)/gen
#include "host/cli.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {

std::string version_text(const char* tool) {
  std::string s = std::string(tool) + " " DTRT_VERSION " (DriveTok-RT, git " DTRT_GIT ")\nkernel sets:";
  const kern::KernelSet* sets[8];
  const int n = kern::available_kernels(sets, 8);
  for (int i = 0; i < n; ++i) s += std::string(" ") + sets[i]->name;
  s += " (auto: " + std::string(kern::kernels().name) + ")";
  if (*kern::bf16_linear_tile()) s += std::string("\nx86-avx512 bf16 Linear tile: ") + kern::bf16_linear_tile();
  s += std::string("\ncpu: ") + kern::cpu_features();
  return s;
}

}  // namespace dtrt
