#include "gemm_small_n.h"

#include <algorithm>
#include <array>
#include <utility>
#include <vector>

#include "workspace.h"

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace ipress::kernels::detail {

#if defined(__AVX512F__)
namespace {

// GCC 12's _mm512_reduce_add_ps starts from an undefined vector, which -W(maybe-)uninitialized
// reports wherever dot_rows inlines it (a known false positive of the headers): off for dot_rows.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
// Not transposed, A (M, K): C[m, n] = dot(A[m, :], B[:, n]). B is first copied transposed into
// bt (N, kp), kp = K rounded up to 16 with zero padding, so both operands stream along k: R rows
// of A share each bt load, N * R accumulators, one horizontal sum per element. Each element's
// sum is its own accumulator's, in k order, whatever R and the element's row block or column
// group: blocking changes the speed, never the bits.
template <int N, int R>
void dot_rows(int64_t m0, int64_t K, int64_t kp, float alpha, const float* A, int64_t lda,
              const float* bt, float beta, float* C, int64_t ldc) {
  __m512 acc[R][N];
  for (int r = 0; r < R; ++r)
    for (int n = 0; n < N; ++n) acc[r][n] = _mm512_setzero_ps();
  const int64_t kfull = K / 16 * 16;
  for (int64_t k = 0; k < kfull; k += 16) {
    __m512 a[R];
    for (int r = 0; r < R; ++r) a[r] = _mm512_loadu_ps(A + (m0 + r) * lda + k);
    for (int n = 0; n < N; ++n) {
      const __m512 b = _mm512_loadu_ps(bt + n * kp + k);
      for (int r = 0; r < R; ++r) acc[r][n] = _mm512_fmadd_ps(a[r], b, acc[r][n]);
    }
  }
  if (kfull < K) {
    const __mmask16 tail = static_cast<__mmask16>((1u << (K - kfull)) - 1u);
    __m512 a[R];
    for (int r = 0; r < R; ++r) a[r] = _mm512_maskz_loadu_ps(tail, A + (m0 + r) * lda + kfull);
    for (int n = 0; n < N; ++n) {
      const __m512 b = _mm512_loadu_ps(bt + n * kp + kfull);
      for (int r = 0; r < R; ++r) acc[r][n] = _mm512_fmadd_ps(a[r], b, acc[r][n]);
    }
  }
  for (int r = 0; r < R; ++r) {
    float* c = C + (m0 + r) * ldc;
    for (int n = 0; n < N; ++n) {
      const float v = alpha * _mm512_reduce_add_ps(acc[r][n]);
      c[n] = beta == 0.0f ? v : v + beta * c[n];
    }
  }
}

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

// Transposed, A (K, M): 16 consecutive m of one A row form a vector, so R blocks of 16 rows of C
// accumulate acc[r][n] += A[k, m0 + 16 r ..] * B[k, n] (B entries broadcast), then transpose out.
template <int N, int R>
void axpy_rows(int64_t m0, int64_t mcount, int64_t K, float alpha, const float* A, int64_t lda,
               const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  // Every index of acc is a constant (the loops unrolled), so it lives in registers only: with
  // the epilogue's loop over r left rolled, GCC kept acc in memory and stored all R x N
  // accumulators on every k, which held this kernel to 5 GB/s of A (12 GB/s now, 2048 x 4 x 512).
  __m512 acc[R][N];
#pragma GCC unroll 16
  for (int r = 0; r < R; ++r)
#pragma GCC unroll 16
    for (int n = 0; n < N; ++n) acc[r][n] = _mm512_setzero_ps();
  __mmask16 mask[R];
#pragma GCC unroll 16
  for (int r = 0; r < R; ++r) {
    const int64_t left = std::clamp<int64_t>(mcount - 16 * r, 0, 16);
    mask[r] = static_cast<__mmask16>((1u << left) - 1u);
  }
  for (int64_t k = 0; k < K; ++k) {
    const float* ak = A + k * lda + m0;
    __m512 a[R];
#pragma GCC unroll 16
    for (int r = 0; r < R; ++r) a[r] = _mm512_maskz_loadu_ps(mask[r], ak + 16 * r);
    const float* bk = B + k * ldb;
#pragma GCC unroll 16
    for (int n = 0; n < N; ++n) {
      const __m512 b = _mm512_set1_ps(bk[n]);
#pragma GCC unroll 16
      for (int r = 0; r < R; ++r) acc[r][n] = _mm512_fmadd_ps(a[r], b, acc[r][n]);
    }
  }
  alignas(64) float out[R][N][16];
#pragma GCC unroll 16
  for (int r = 0; r < R; ++r)
#pragma GCC unroll 16
    for (int n = 0; n < N; ++n) _mm512_store_ps(out[r][n], acc[r][n]);
  for (int r = 0; r < R; ++r) {
    const int64_t rows = std::clamp<int64_t>(mcount - 16 * r, 0, 16);
    for (int64_t i = 0; i < rows; ++i) {
      float* c = C + (m0 + 16 * r + i) * ldc;
      for (int n = 0; n < N; ++n) {
        const float v = alpha * out[r][n][i];
        c[n] = beta == 0.0f ? v : v + beta * c[n];
      }
    }
  }
}

template <int N>
void small_n(bool trans_a, int64_t M, int64_t K, float alpha, const float* A, int64_t lda,
             const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  if (trans_a) {
    constexpr int R = N <= 4 ? 4 : N <= 8 ? 2 : 1;  // R * N accumulators <= 16
    for (int64_t m = 0; m < M; m += 16 * R)
      axpy_rows<N, R>(m, std::min<int64_t>(16 * R, M - m), K, alpha, A, lda, B, ldb, beta, C, ldc);
    return;
  }
  const int64_t kp = (K + 15) / 16 * 16;
  // On a cache line, so that no bt load splits two lines (with the vector's own start, 16 bytes
  // past a line, this kernel read the batch-1 U-Net's weights at 13 GB/s instead of 19;
  // bench/RESULTS.md, session 24).
  thread_local std::vector<float> bt_buffer;
  float* bt = line_aligned(bt_buffer, static_cast<size_t>(N * kp));
  for (int n = 0; n < N; ++n) {
    for (int64_t k = 0; k < K; ++k) bt[n * kp + k] = B[k * ldb + n];
    std::fill(bt + n * kp + K, bt + (n + 1) * kp, 0.0f);
  }
  // A streams from memory (a batch-1 U-Net's weights), so the blocks are as tall as the 32
  // registers allow: R x W accumulators, R rows of A and one bt vector. Past 4 columns a block of
  // rows makes two passes, columns 0-3 and then 4..N-1, the second reading its rows of A from L2:
  // one pass of 8 columns holds only 2-3 rows and reloads all of bt from L2 for every 2 rows of A.
  // Measured on this machine (M 1024, K 5120, 64-byte aligned): 4 columns 19-20 GB/s of A with 4
  // rows, 24 with 6; 8 columns 10-11 GB/s in one pass of 2-3 rows, 18 in two passes of 6.
  constexpr int W0 = N <= 4 ? N : 4, W1 = N - W0;
  constexpr int R = N == 1 || N == 2 ? 8 : N == 3 ? 7 : 6;
  int64_t m = 0;
  for (; m + R <= M; m += R) {
    dot_rows<W0, R>(m, K, kp, alpha, A, lda, bt, beta, C, ldc);
    if constexpr (W1 > 0) dot_rows<W1, R>(m, K, kp, alpha, A, lda, bt + W0 * kp, beta, C + W0, ldc);
  }
  for (; m < M; ++m) {
    dot_rows<W0, 1>(m, K, kp, alpha, A, lda, bt, beta, C, ldc);
    if constexpr (W1 > 0) dot_rows<W1, 1>(m, K, kp, alpha, A, lda, bt + W0 * kp, beta, C + W0, ldc);
  }
}

using Fn = void (*)(bool, int64_t, int64_t, float, const float*, int64_t, const float*, int64_t,
                    float, float*, int64_t);

template <size_t... I>
constexpr std::array<Fn, sizeof...(I)> table(std::index_sequence<I...>) {
  return {&small_n<int(I) + 1>...};
}

}  // namespace

bool gemm_small_n(bool trans_a, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
                  int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  if (N < 1 || N > kSmallN || M < 1 || K < 1) return false;
  // Not transposed, 9..16 columns: N + 1 loads per N FMAs and N horizontal sums per row lose to
  // Eigen's packed kernel (bench/bm_gemm: 64 x 16 x 320 took 14.3 vs 11.0 us CPU); 1..8 win 1.5-7x.
  // A 4 x 4-blocked dot form for 9..64 columns (ResNet's deep stages at batch 1) was tried and
  // lost too: 512 x 20 x 4608 2.42 vs 1.93 ms, 512 x 63 x 4608 4.75 vs 3.42 ms CPU.
  if (!trans_a && N > 8) return false;
  static constexpr auto kernels = table(std::make_index_sequence<kSmallN>{});
  kernels[N - 1](trans_a, M, K, alpha, A, lda, B, ldb, beta, C, ldc);
  return true;
}

#else

bool gemm_small_n(bool, int64_t, int64_t, int64_t, float, const float*, int64_t, const float*,
                  int64_t, float, float*, int64_t) {
  return false;
}

#endif

}  // namespace ipress::kernels::detail
