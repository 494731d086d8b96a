#include "ipress/base/threads.h"

#include <atomic>
#include <cstdlib>

#include <omp.h>

namespace ipress {
namespace {

int all_cores() {
  const int n = omp_get_num_procs();
  return n > 0 ? n : 1;
}

int initial_threads() {
  if (const char* env = std::getenv("IPRESS_NUM_THREADS")) {
    char* end = nullptr;
    const long v = std::strtol(env, &end, 10);
    if (end != env && *end == '\0' && v > 0 && v < 4096) return static_cast<int>(v);
  }
  return all_cores();
}

std::atomic<int>& current() {
  static std::atomic<int> n{initial_threads()};
  return n;
}

}  // namespace

void set_num_threads(int n) { current().store(n > 0 ? n : all_cores()); }

int num_threads() { return current().load(std::memory_order_relaxed); }

}  // namespace ipress
