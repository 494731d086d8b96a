// Reference matrix products: plain loops, double accumulation, one thread.
#include "ipress/kernels/gemm.h"
#include "ipress/kernels/naive.h"

#include "check.h"

namespace ipress::kernels {

void gemm_naive(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                int64_t ldc) {
  detail::check_gemm("gemm_naive", trans_a, trans_b, M, N, K, lda, ldb, ldc);
  for (int64_t i = 0; i < M; ++i) {
    for (int64_t j = 0; j < N; ++j) {
      double acc = 0.0;
      for (int64_t p = 0; p < K; ++p) {
        const float a = trans_a ? A[p * lda + i] : A[i * lda + p];
        const float b = trans_b ? B[j * ldb + p] : B[p * ldb + j];
        acc += static_cast<double>(a) * b;
      }
      float& c = C[i * ldc + j];
      c = static_cast<float>(alpha * acc + (beta == 0.0f ? 0.0 : static_cast<double>(beta) * c));
    }
  }
}

void gemm_batched_naive(bool trans_a, bool trans_b, int64_t count, int64_t M, int64_t N,
                        int64_t K, float alpha, const float* A, int64_t lda, int64_t stride_a,
                        const float* B, int64_t ldb, int64_t stride_b, float beta, float* C,
                        int64_t ldc, int64_t stride_c) {
  detail::require(count >= 0, "gemm_batched_naive: negative count");
  for (int64_t b = 0; b < count; ++b)
    gemm_naive(trans_a, trans_b, M, N, K, alpha, A + b * stride_a, lda, B + b * stride_b, ldb,
               beta, C + b * stride_c, ldc);
}

}  // namespace ipress::kernels
