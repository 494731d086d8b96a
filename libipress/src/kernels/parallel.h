#pragma once
// Thread-count policy shared by the kernels (private to libipress/src/kernels).
// On 2 shared cores, waking a second OpenMP thread costs more than it saves on small work,
// so each kernel asks threads_for(work) with its approximate FLOP (or element) count.
#include <algorithm>
#include <cstdint>

#include "ipress/core/threads.h"

namespace ipress::kernels::detail {

/// Threads to use for `work` units when one thread should get at least `min_per_thread`.
inline int threads_for(double work, double min_per_thread = 2.0e5) {
  const int nt = num_threads();
  if (nt <= 1) return 1;
  const double by_work = work / min_per_thread;
  return by_work < 2.0 ? 1 : static_cast<int>(std::min<double>(nt, by_work));
}

}  // namespace ipress::kernels::detail
