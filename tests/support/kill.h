#pragma once
// Test helpers for the reliability tests: start the ipress binary in a child process and SIGKILL
// it (or send it a signal) once a condition holds, e.g. "the first parts are written", or run it
// with a file-size limit that makes its writes fail as on a full disk.
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "support/run_command.h"

namespace ipress::testing {

/// The text of a log file, which is then removed.
inline std::string read_and_remove(const std::string& log) {
  std::string text;
  if (std::FILE* f = std::fopen(log.c_str(), "r")) {
    char buf[4096];
    size_t n = 0;
    while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) text.append(buf, n);
    std::fclose(f);
  }
  std::remove(log.c_str());
  return text;
}

/// In a forked child: stdout and stderr to log, then exec the ipress binary with args.
[[noreturn]] inline void exec_ipress(std::vector<std::string> all, const std::string& log) {
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  if (std::freopen(log.c_str(), "w", stdout) == nullptr || ::dup2(::fileno(stdout), 2) < 0) ::_exit(126);
  ::execv(argv[0], argv.data());
  ::_exit(127);
}

struct KillResult {
  bool killed = false;  // false: the process ended by itself before the condition held
  int status = 0;       // waitpid status
};

/// Runs `ipress args...` (output discarded, in its own process group) and kills the group with
/// SIGKILL as soon as ready() is true, polling every 10 ms for at most timeout_s; returns once
/// every process of the group is gone.
inline KillResult run_and_kill_when(const std::vector<std::string>& args, const std::function<bool()>& ready,
                                    double timeout_s = 120) {
  const std::string bin = ipress_binary();
  std::vector<std::string> all = {bin};
  all.insert(all.end(), args.begin(), args.end());
  const pid_t pid = ::fork();
  if (pid < 0) return {};
  if (pid == 0) {
    ::setpgid(0, 0);  // its own process group: the kill takes the child stages it starts too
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
      ::kill(-pid, SIGKILL);
      ::waitpid(pid, &r.status, 0);
      r.killed = WIFSIGNALED(r.status);
      // every process of the group gone (their locks released) before the caller reruns
      while (::kill(-pid, 0) == 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
      return r;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::kill(pid, SIGKILL);
  ::waitpid(pid, &r.status, 0);
  return r;
}

}  // namespace ipress::testing

namespace ipress::testing {

struct SignalResult {
  bool signalled = false;  // the signal was sent before the process ended by itself
  int exit_code = -1;      // WEXITSTATUS, or 128 + signal when it died of one
  double seconds_to_exit = 0;  // from the signal to the exit
  std::string output;      // stdout + stderr
};

/// Runs `ipress args...` (output captured in a file) and sends `sig` once ready() holds; waits for
/// the process to end by itself (up to timeout_s after the signal, then SIGKILL).
inline SignalResult run_and_signal_when(const std::vector<std::string>& args, const std::function<bool()>& ready, int sig,
                                        double timeout_s = 60) {
  const std::string bin = ipress_binary();
  const std::string log = "/tmp/ipress_signal_" + std::to_string(::getpid()) + ".log";
  std::vector<std::string> all = {bin};
  all.insert(all.end(), args.begin(), args.end());
  const pid_t pid = ::fork();
  SignalResult r;
  if (pid < 0) return r;
  if (pid == 0) exec_ipress(all, log);
  int status = 0;
  auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < 120) {
    if (::waitpid(pid, &status, WNOHANG) == pid) break;
    if (ready()) {
      ::kill(pid, sig);
      r.signalled = true;
      const auto ts = std::chrono::steady_clock::now();
      while (::waitpid(pid, &status, WNOHANG) != pid) {
        if (std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count() > timeout_s) {
          ::kill(pid, SIGKILL);
          ::waitpid(pid, &status, 0);
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      r.seconds_to_exit = std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count();
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.output = read_and_remove(log);
  return r;
}

}  // namespace ipress::testing

namespace ipress::testing {

/// Runs `ipress args...` with its file sizes limited to max_file_bytes (RLIMIT_FSIZE, SIGXFSZ
/// ignored, so a write past the limit fails with EFBIG as on a full disk); returns exit code and
/// output.
inline CommandResult run_with_file_limit(const std::vector<std::string>& args, long max_file_bytes) {
  const std::string bin = ipress_binary();
  const std::string log = "/tmp/ipress_limited_" + std::to_string(::getpid()) + ".log";
  std::vector<std::string> all = {bin};
  all.insert(all.end(), args.begin(), args.end());
  CommandResult r;
  const pid_t pid = ::fork();
  if (pid < 0) return r;
  if (pid == 0) {
    ::signal(SIGXFSZ, SIG_IGN);
    struct rlimit lim {};
    lim.rlim_cur = lim.rlim_max = static_cast<rlim_t>(max_file_bytes);
    if (::setrlimit(RLIMIT_FSIZE, &lim) != 0) ::_exit(125);
    exec_ipress(all, log);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.output = read_and_remove(log);
  return r;
}

}  // namespace ipress::testing
