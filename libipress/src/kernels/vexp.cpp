// Row exp and max. On AVX-512 builds: our own 16-lane exp (Cephes' expf reduction and degree-5
// polynomial, then VSCALEFPS for the power of two) with masked loads and stores for the row's
// tail, so every element takes the same path and its result depends only on its value. Elsewhere
// Eigen's packet exp, on rows copied in chunks to an aligned buffer for the same reason.
#include "vexp.h"

#if defined(__AVX512F__)
#include <immintrin.h>

#include <limits>

#include "gemm_blocking.h"  // lanes
// GCC 12's reduce intrinsics start from an undefined vector, which -Wuninitialized reports once
// inlined (gemm_blocking.h silences the -Wmaybe-uninitialized form of the same false positive).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
#else
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <Eigen/Core>
#endif

namespace ipress::kernels::detail {

#if defined(__AVX512F__)
namespace {

// exp(x) per lane, within ~2 ulp of exp. x = n ln2 + r with n = round(x log2 e) and |r| <=
// ln2 / 2 (ln2 in two parts, so r is exact to float precision); exp(r) = 1 + r + r^2 p(r) with
// Cephes' coefficients; the result p * 2^n by VSCALEFPS, which also gives 0 below the denormals
// and inf above FLT_MAX. x is clamped to [-104, 88.8] first (exp(-104) is below the smallest
// denormal) with NaN passed through, so -inf gives 0 and NaN stays NaN.
inline __m512 exp16(__m512 x) {
  x = _mm512_max_ps(_mm512_set1_ps(-104.0f), x);  // NaN in x is returned as x
  x = _mm512_min_ps(_mm512_set1_ps(88.8f), x);
  const __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)),
                                        _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693359375f), x);
  r = _mm512_fnmadd_ps(n, _mm512_set1_ps(-2.12194440e-4f), r);
  __m512 p = _mm512_set1_ps(1.9875691500e-4f);
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.3981999507e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(8.3334519073e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(4.1665795894e-2f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.6666665459e-1f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(5.0000001201e-1f));
  p = _mm512_fmadd_ps(p, _mm512_mul_ps(r, r), _mm512_add_ps(r, _mm512_set1_ps(1.0f)));
  return _mm512_scalef_ps(p, n);
}

}  // namespace

float max_of(const float* x, int64_t n) {
  const __m512 lowest = _mm512_set1_ps(-std::numeric_limits<float>::infinity());
  __m512 m = lowest;
  for (int64_t i = 0; i < n; i += 16)
    m = _mm512_max_ps(m, _mm512_mask_loadu_ps(lowest, lanes(n - i), x + i));
  return _mm512_reduce_max_ps(m);
}

float exp_shifted(const float* x, int64_t n, float shift, float* y) {
  const __m512 s = _mm512_set1_ps(shift);
  __m512 total = _mm512_setzero_ps();
  for (int64_t i = 0; i < n; i += 16) {
    const __mmask16 k = lanes(n - i);
    const __m512 e = exp16(_mm512_sub_ps(_mm512_maskz_loadu_ps(k, x + i), s));
    _mm512_mask_storeu_ps(y + i, k, e);
    total = _mm512_add_ps(total, _mm512_maskz_mov_ps(k, e));
  }
  return _mm512_reduce_add_ps(total);
}

#else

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

#endif

}  // namespace ipress::kernels::detail
