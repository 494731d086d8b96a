#include "runtime_env.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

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

std::string command_line() {
  std::ifstream f("/proc/self/cmdline", std::ios::binary);
  std::string all((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::string out, arg;
  auto flush = [&]() {
    const bool plain = !arg.empty() && arg.find_first_not_of(
                                           "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_./=,:@+") ==
                                           std::string::npos;
    std::string quoted = "'";
    for (char c : arg) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
    out += (out.empty() ? "" : " ") + (plain ? arg : quoted + "'");
    arg.clear();
  };
  for (char c : all) {
    if (c == '\0') flush();
    else arg += c;
  }
  if (!arg.empty()) flush();
  return out;
}

}  // namespace ipress::apps
