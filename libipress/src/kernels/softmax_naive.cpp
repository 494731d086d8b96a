// Reference softmax / log-softmax: plain loops in double, one thread.
#include <cmath>

#include "check.h"
#include "ipress/kernels/naive.h"
#include "ipress/kernels/softmax.h"

namespace ipress::kernels {

void softmax_forward_naive(int64_t R, int64_t D, const float* x, float* y) {
  detail::check_rows("softmax_forward_naive", R, D);
  for (int64_t r = 0; r < R; ++r) {
    const float* xr = x + r * D;
    double m = xr[0];
    for (int64_t d = 1; d < D; ++d) m = std::fmax(m, xr[d]);
    double sum = 0.0;
    for (int64_t d = 0; d < D; ++d) sum += std::exp(xr[d] - m);
    for (int64_t d = 0; d < D; ++d) y[r * D + d] = static_cast<float>(std::exp(xr[d] - m) / sum);
  }
}

void softmax_backward_naive(int64_t R, int64_t D, const float* y, const float* dy, float* dx) {
  detail::check_rows("softmax_backward_naive", R, D);
  for (int64_t r = 0; r < R; ++r) {
    double dot = 0.0;
    for (int64_t d = 0; d < D; ++d) dot += static_cast<double>(dy[r * D + d]) * y[r * D + d];
    for (int64_t d = 0; d < D; ++d)
      dx[r * D + d] = static_cast<float>(y[r * D + d] * (dy[r * D + d] - dot));
  }
}

void log_softmax_forward_naive(int64_t R, int64_t D, const float* x, float* y) {
  detail::check_rows("log_softmax_forward_naive", R, D);
  for (int64_t r = 0; r < R; ++r) {
    const float* xr = x + r * D;
    double m = xr[0];
    for (int64_t d = 1; d < D; ++d) m = std::fmax(m, xr[d]);
    double sum = 0.0;
    for (int64_t d = 0; d < D; ++d) sum += std::exp(xr[d] - m);
    const double lse = m + std::log(sum);
    for (int64_t d = 0; d < D; ++d) y[r * D + d] = static_cast<float>(xr[d] - lse);
  }
}

void log_softmax_backward_naive(int64_t R, int64_t D, const float* y, const float* dy,
                                float* dx) {
  detail::check_rows("log_softmax_backward_naive", R, D);
  for (int64_t r = 0; r < R; ++r) {
    double sum = 0.0;
    for (int64_t d = 0; d < D; ++d) sum += dy[r * D + d];
    for (int64_t d = 0; d < D; ++d)
      dx[r * D + d] = static_cast<float>(dy[r * D + d] - std::exp(double(y[r * D + d])) * sum);
  }
}

}  // namespace ipress::kernels
