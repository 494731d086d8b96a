#pragma once
// Static parallel loops for the kernels (private to libipress/src/kernels). The split depends
// only on the thread count, so the same thread count always gives bitwise the same result.
#include <omp.h>

#include <algorithm>
#include <cstdint>

#include "workspace.h"

namespace ipress::kernels::detail {

/// f(i) for i in [0, n), statically split over nt threads.
template <class F>
void parallel_for(int nt, int64_t n, F&& f) {
  if (nt <= 1 || n < 2) {
    for (int64_t i = 0; i < n; ++i) f(i);
    return;
  }
#pragma omp parallel for num_threads(nt) schedule(static)
  for (int64_t i = 0; i < n; ++i) f(i);
}

/// Items [0, n) in contiguous static chunks over nt threads; body(item, part, first) adds item's
/// contribution into part (size part_size floats; overwriting it when first is true). The
/// per-thread parts are summed into out in thread order. out == nullptr: part is nullptr too.
template <class F>
void parallel_sum(int nt, int64_t n, float* out, int64_t part_size, F&& body) {
  nt = static_cast<int>(std::min<int64_t>({nt, n, 64}));
  if (nt <= 1) {
    for (int64_t i = 0; i < n; ++i) body(i, out, i == 0);
    return;
  }
  float* parts[64] = {};
#pragma omp parallel num_threads(nt)
  {
    const int t = omp_get_thread_num(), T = omp_get_num_threads();
    const int64_t i0 = n * t / T, i1 = n * (t + 1) / T;
    float* part = out == nullptr ? nullptr
                  : t == 0       ? out
                                 : workspace(Slot::kPartial, static_cast<std::size_t>(part_size));
    for (int64_t i = i0; i < i1; ++i) body(i, part, i == i0);
    parts[t] = i1 > i0 ? part : nullptr;
#pragma omp barrier
    if (out != nullptr) {
#pragma omp for schedule(static)
      for (int64_t e = 0; e < part_size; ++e) {
        float acc = parts[0] ? out[e] : 0.0f;
        for (int u = 1; u < T; ++u)
          if (parts[u]) acc += parts[u][e];
        out[e] = acc;
      }
    }
  }
}

}  // namespace ipress::kernels::detail
