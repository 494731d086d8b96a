// Fast softmax / log-softmax: rows in parallel, vectorised max / exp / sum per row. Each row is
// computed the same way whatever the thread count (bitwise identical results).
#include <omp.h>

#include <algorithm>
#include <cmath>

#include "check.h"
#include "ipress/kernels/softmax.h"
#include "parallel.h"
#include "parallel_sum.h"
#include "vexp.h"

namespace ipress::kernels {
namespace {

int threads(double elements) {
  return detail::threads_for(elements, 3.0e4);
}

inline float row_max(const float* x, int64_t D) { return detail::max_of(x, D); }

}  // namespace

void softmax_forward(int64_t R, int64_t D, const float* x, float* y) {
  detail::check_rows("softmax_forward", R, D);
  detail::parallel_for(threads(double(R) * D), R, [&](int64_t r) {
    const float* xr = x + r * D;
    float* yr = y + r * D;
    const float sum = detail::exp_shifted(xr, D, row_max(xr, D), yr);
    const float inv = 1.0f / sum;
#pragma omp simd
    for (int64_t d = 0; d < D; ++d) yr[d] *= inv;
  });
}

void softmax_backward(int64_t R, int64_t D, const float* y, const float* dy, float* dx) {
  detail::check_rows("softmax_backward", R, D);
  detail::parallel_for(threads(double(R) * D), R, [&](int64_t r) {
    const float* yr = y + r * D;
    const float* g = dy + r * D;
    float* o = dx + r * D;
    float dot = 0.0f;
#pragma omp simd reduction(+ : dot)
    for (int64_t d = 0; d < D; ++d) dot += yr[d] * g[d];
#pragma omp simd
    for (int64_t d = 0; d < D; ++d) o[d] = yr[d] * (g[d] - dot);
  });
}

void log_softmax_forward(int64_t R, int64_t D, const float* x, float* y) {
  detail::check_rows("log_softmax_forward", R, D);
  detail::parallel_for(threads(double(R) * D), R, [&](int64_t r) {
    const float* xr = x + r * D;
    float* yr = y + r * D;
    const float m = row_max(xr, D);
    // exp into y as scratch, then overwrite with x - lse (reading x, so y may alias x only
    // if we keep x: compute the sum without storing when aliased).
    float sum;
    if (yr == xr) {
      sum = 0.0f;
      for (int64_t d = 0; d < D; ++d) sum += std::exp(xr[d] - m);
    } else {
      sum = detail::exp_shifted(xr, D, m, yr);
    }
    const float lse = m + std::log(sum);
#pragma omp simd
    for (int64_t d = 0; d < D; ++d) yr[d] = xr[d] - lse;
  });
}

void log_softmax_backward(int64_t R, int64_t D, const float* y, const float* dy, float* dx) {
  detail::check_rows("log_softmax_backward", R, D);
  detail::parallel_for(threads(double(R) * D), R, [&](int64_t r) {
    const float* yr = y + r * D;
    const float* g = dy + r * D;
    float* o = dx + r * D;
    float sum = 0.0f;
#pragma omp simd reduction(+ : sum)
    for (int64_t d = 0; d < D; ++d) sum += g[d];
    for (int64_t d = 0; d < D; ++d) o[d] = g[d] - std::exp(yr[d]) * sum;
  });
}

}  // namespace ipress::kernels
