#include "runtime_env.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>

namespace ipress::apps {

void ensure_passive_omp_wait(char** argv) {
  // libgomp reads OMP_WAIT_POLICY once, when it is loaded, before main() runs. With the default
  // (spinning) policy and 2 threads, small kernels on this class of VM stall badly (a layer norm
  // 0.25 ms -> 17.6 ms; see bench/RESULTS.md), so the tool re-executes itself once with the passive
  // policy unless the user chose a policy explicitly.
  if (std::getenv("OMP_WAIT_POLICY") != nullptr) return;
  if (setenv("OMP_WAIT_POLICY", "PASSIVE", 1) != 0) return;
  execv("/proc/self/exe", argv);
  // execv only returns on failure: run on with the default policy.
  std::fprintf(stderr, "ipress: warning: could not re-execute with OMP_WAIT_POLICY=PASSIVE\n");
}

std::string self_executable() {
  std::error_code ec;
  const std::filesystem::path p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : p.string();
}

}  // namespace ipress::apps
