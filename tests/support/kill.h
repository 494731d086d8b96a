#pragma once
// Test helper: start the ipress binary in a child process and SIGKILL it once a condition holds
// (e.g. "the first parts are written"), to test that a killed stage leaves no half-written output
// and resumes.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "support/run_command.h"

namespace ipress::testing {

struct KillResult {
  bool killed = false;  // false: the process ended by itself before the condition held
  int status = 0;       // waitpid status
};

/// Runs `ipress args...` (output discarded) and kills it with SIGKILL as soon as ready() is true,
/// polling every 10 ms for at most timeout_s.
inline KillResult run_and_kill_when(const std::vector<std::string>& args, const std::function<bool()>& ready,
                                    double timeout_s = 120) {
  const std::string bin = ipress_binary();
  std::vector<std::string> all = {bin};
  all.insert(all.end(), args.begin(), args.end());
  const pid_t pid = ::fork();
  if (pid < 0) return {};
  if (pid == 0) {
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    if (std::freopen("/dev/null", "w", stdout) == nullptr || std::freopen("/dev/null", "w", stderr) == nullptr) ::_exit(126);
    ::execv(bin.c_str(), argv.data());
    ::_exit(127);
  }
  KillResult r;
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < timeout_s) {
    if (::waitpid(pid, &r.status, WNOHANG) == pid) return r;
    if (ready()) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &r.status, 0);
      r.killed = WIFSIGNALED(r.status);
      return r;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::kill(pid, SIGKILL);
  ::waitpid(pid, &r.status, 0);
  return r;
}

}  // namespace ipress::testing
