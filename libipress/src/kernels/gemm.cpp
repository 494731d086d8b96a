// Matrix products through Eigen's GEMM (the only place Eigen products are instantiated, to keep
// compile times down). Eigen parallelises a product with OpenMP using the calling thread's
// omp_get_max_threads(), and runs it serially inside an enclosing parallel region; we set that
// ICV around each call (it is per thread, so concurrent callers do not interfere) instead of the
// process-global Eigen::setNbThreads.
#include "ipress/kernels/gemm.h"

// gcc 12 reports false -Wmaybe-uninitialized inside its own AVX-512 intrinsics used by Eigen.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <Eigen/Core>
#pragma GCC diagnostic pop
#include <omp.h>

#include "check.h"
#include "parallel.h"

namespace ipress::kernels {
namespace {

using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstMap = Eigen::Map<const RowMat, Eigen::Unaligned, Eigen::OuterStride<>>;
using Map = Eigen::Map<RowMat, Eigen::Unaligned, Eigen::OuterStride<>>;

template <class OpA, class OpB>
void product(const OpA& a, const OpB& b, float alpha, float beta, Map& c) {
  if (beta == 0.0f) {
    c.noalias() = alpha * (a * b);
  } else {
    if (beta != 1.0f) c *= beta;
    c.noalias() += alpha * (a * b);
  }
}

void gemm_eigen(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                int64_t ldc) {
  Map c(C, M, N, Eigen::OuterStride<>(ldc));
  if (K == 0 || alpha == 0.0f) {
    if (beta == 0.0f) c.setZero();
    else if (beta != 1.0f) c *= beta;
    return;
  }
  const ConstMap a(A, trans_a ? K : M, trans_a ? M : K, Eigen::OuterStride<>(lda));
  const ConstMap b(B, trans_b ? N : K, trans_b ? K : N, Eigen::OuterStride<>(ldb));
  if (!trans_a && !trans_b) product(a, b, alpha, beta, c);
  else if (trans_a && !trans_b) product(a.transpose(), b, alpha, beta, c);
  else if (!trans_a && trans_b) product(a, b.transpose(), alpha, beta, c);
  else product(a.transpose(), b.transpose(), alpha, beta, c);
}

// Runs f with the calling thread's OpenMP team size set to n, restoring it afterwards.
template <class F>
void with_omp_threads(int n, F&& f) {
  const int prev = omp_get_max_threads();
  if (prev != n) omp_set_num_threads(n);
  f();
  if (prev != n) omp_set_num_threads(prev);
}

}  // namespace

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
          const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
          int64_t ldc) {
  detail::check_gemm("gemm", trans_a, trans_b, M, N, K, lda, ldb, ldc);
  if (M == 0 || N == 0) return;
  const int nt = omp_in_parallel() ? 1 : detail::threads_for(2.0 * M * N * K, 4.0e6);
  with_omp_threads(nt, [&] {
    gemm_eigen(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
  });
}

void gemm_serial(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                 const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                 int64_t ldc) {
  detail::check_gemm("gemm_serial", trans_a, trans_b, M, N, K, lda, ldb, ldc);
  if (M == 0 || N == 0) return;
  with_omp_threads(1, [&] {
    gemm_eigen(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
  });
}

void gemm_batched(bool trans_a, bool trans_b, int64_t count, int64_t M, int64_t N, int64_t K,
                  float alpha, const float* A, int64_t lda, int64_t stride_a, const float* B,
                  int64_t ldb, int64_t stride_b, float beta, float* C, int64_t ldc,
                  int64_t stride_c) {
  detail::require(count >= 0, "gemm_batched: negative count " + std::to_string(count));
  detail::check_gemm("gemm_batched", trans_a, trans_b, M, N, K, lda, ldb, ldc);
  if (count == 0 || M == 0 || N == 0) return;
  const double flops = 2.0 * M * N * K;
  const int nt = omp_in_parallel() ? 1 : detail::threads_for(flops * count, 4.0e6);
  // Many matrices: one serial product per matrix, split statically across threads (the same
  // thread count always gives the same result). Few: Eigen's parallel product for each.
  if (nt > 1 && count >= 2 * nt) {
#pragma omp parallel for num_threads(nt) schedule(static)
    for (int64_t i = 0; i < count; ++i)
      gemm_eigen(trans_a, trans_b, M, N, K, alpha, A + i * stride_a, lda, B + i * stride_b, ldb,
                 beta, C + i * stride_c, ldc);
    return;
  }
  const int inner = detail::threads_for(flops, 4.0e6);
  with_omp_threads(std::min(nt, inner), [&] {
    for (int64_t i = 0; i < count; ++i)
      gemm_eigen(trans_a, trans_b, M, N, K, alpha, A + i * stride_a, lda, B + i * stride_b, ldb,
                 beta, C + i * stride_c, ldc);
  });
}

}  // namespace ipress::kernels
