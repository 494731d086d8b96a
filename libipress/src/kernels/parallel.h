#pragma once
// Thread-count policy shared by the kernels (private to libipress/src/kernels).
// On 2 shared cores, waking a second OpenMP thread costs more than it saves on small work,
// so each kernel asks threads_for(work) with its approximate FLOP (or element) count. Inside a
// parallel region (a caller's own threads) the answer is 1: kernels never nest teams.
#include <omp.h>

#include <algorithm>
#include <cstdint>

#include "ipress/base/threads.h"

namespace ipress::kernels::detail {

/// Threads to use for `work` units when one thread should get at least `min_per_thread`; 1
/// inside an OpenMP parallel region.
inline int threads_for(double work, double min_per_thread = 2.0e5) {
  const int nt = num_threads();
  if (nt <= 1 || omp_in_parallel()) return 1;
  const double by_work = work / min_per_thread;
  return by_work < 2.0 ? 1 : static_cast<int>(std::min<double>(nt, by_work));
}

}  // namespace ipress::kernels::detail
