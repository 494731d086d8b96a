// Rows are processed in chunks copied to an aligned local buffer, so which elements take
// Eigen's packet path (vs its scalar prologue) never depends on the caller's alignment: the
// result for an element depends only on its value and its position in the row.
#include "vexp.h"

#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <Eigen/Core>

namespace ipress::kernels::detail {

float max_of(const float* x, int64_t n) {
  return Eigen::Map<const Eigen::ArrayXf>(x, n).maxCoeff();
}

float exp_shifted(const float* x, int64_t n, float shift, float* y) {
  constexpr int64_t kChunk = 256;
  alignas(64) float buf[kChunk];
  float total = 0.0f;
  for (int64_t i0 = 0; i0 < n; i0 += kChunk) {
    const int64_t m = n - i0 < kChunk ? n - i0 : kChunk;
    for (int64_t i = 0; i < m; ++i) buf[i] = x[i0 + i] - shift;
    Eigen::Map<Eigen::ArrayXf, Eigen::Aligned64> a(buf, m);
    a = a.exp();
    float s = 0.0f;
#pragma omp simd reduction(+ : s)
    for (int64_t i = 0; i < m; ++i) {
      y[i0 + i] = buf[i];
      s += buf[i];
    }
    total += s;
  }
  return total;
}

}  // namespace ipress::kernels::detail
