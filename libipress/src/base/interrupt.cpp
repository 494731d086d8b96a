#include "ipress/base/interrupt.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cstring>

namespace ipress {
namespace {

std::atomic<int> g_signal{0};

void on_signal(int sig) {
  if (g_signal.load() != 0) _exit(128 + sig);  // the second one: at once
  request_stop(sig);
  static const char msg[] = "\nipress: stopping at the next safe point (signal again to stop at once)\n";
  const ssize_t n = write(STDERR_FILENO, msg, sizeof msg - 1);
  (void)n;
}

std::string signal_name(int sig) {
  if (sig == SIGINT) return "SIGINT (Ctrl-C)";
  if (sig == SIGTERM) return "SIGTERM";
  return "request " + std::to_string(sig);
}

}  // namespace

void request_stop(int signal_number) noexcept { g_signal.store(signal_number > 0 ? signal_number : 1); }
bool stop_requested() noexcept { return g_signal.load(std::memory_order_relaxed) != 0; }
int stop_signal() noexcept { return g_signal.load(); }
void clear_stop_request() noexcept { g_signal.store(0); }

void install_stop_handlers() {
  struct sigaction sa;
  std::memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

void throw_if_stop_requested(const std::string& stage, const std::string& where, const std::string& resume) {
  if (!stop_requested()) return;
  throw Interrupted(stage + ": stopped by " + signal_name(stop_signal()) + (where.empty() ? "" : " " + where) + "; " +
                    resume);
}

}  // namespace ipress
