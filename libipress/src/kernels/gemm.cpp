// Matrix products: on AVX-512 builds through gemm_avx512.h (packed panels, our micro-kernel) for
// every real matrix product, else (and for single rows/columns, K == 0, alpha == 0) through
// Eigen's GEMM (the only place Eigen products are instantiated, to keep compile times down). Threading: the larger output dimension of C is split into one
// contiguous block per thread, each a serial Eigen product. Measured on the 2 shared cores this
// beats Eigen's own parallel GEMM per busy core (bench/bm_gemm: BM_gemm_split vs
// BM_eigen_gemm, see bench/RESULTS.md): no barriers between panels, so a thread that loses its
// core to another job does not stall the other. Eigen is told to run serially by setting the
// calling thread's OpenMP ICV around each call (per thread, so concurrent callers do not
// interfere) instead of the process-global Eigen::setNbThreads, which must not be called.
// Products with at most 16 output columns and B not transposed go to gemm_small_n.h instead.
#include "ipress/kernels/gemm.h"

// gcc 12 reports false -Wmaybe-uninitialized inside its own AVX-512 intrinsics used by Eigen.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <Eigen/Core>
#pragma GCC diagnostic pop
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <vector>

#include "check.h"
#include "gemm_avx512.h"
#include "gemm_bf16.h"
#include "gemm_small_n.h"
#include "parallel.h"

namespace ipress::kernels {
namespace {

std::atomic<MatmulPrecision> g_precision{MatmulPrecision::kHighest};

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
  // Few output columns (batch-1 conv1d / conv-transpose1d): stream A once instead of packing it.
  if (!trans_b && N <= detail::kSmallN &&
      detail::gemm_small_n(trans_a, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc))
    return;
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

// C = alpha op(A) op(B) + beta C on nt threads: the larger of M, N split into nt blocks
// (block edges on multiples of 16 floats), each block one serial Eigen product.
void gemm_threads(int nt, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K,
                  float alpha, const float* A, int64_t lda, const float* B, int64_t ldb,
                  float beta, float* C, int64_t ldc) {
  const bool split_n = N >= M;
  const int64_t extent = split_n ? N : M;
  nt = static_cast<int>(std::min<int64_t>(nt, (extent + 15) / 16));
  if (nt <= 1) {
    with_omp_threads(1, [&] {
      gemm_eigen(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
    });
    return;
  }
#pragma omp parallel num_threads(nt)
  {
    const int t = omp_get_thread_num(), T = omp_get_num_threads();
    auto edge = [&](int u) { return std::min(extent, (extent * u / T + 15) / 16 * 16); };
    const int64_t e0 = t == 0 ? 0 : edge(t), e1 = t == T - 1 ? extent : edge(t + 1);
    if (e1 > e0) {
      with_omp_threads(1, [&] {
        if (split_n)
          gemm_eigen(trans_a, trans_b, M, e1 - e0, K, alpha, A, lda,
                     trans_b ? B + e0 * ldb : B + e0, ldb, beta, C + e0, ldc);
        else
          gemm_eigen(trans_a, trans_b, e1 - e0, N, K, alpha, trans_a ? A + e0 : A + e0 * lda,
                     lda, B, ldb, beta, C + e0 * ldc, ldc);
      });
    }
  }
}

// One product on nt threads: the packed AVX-512 GEMM (gemm_avx512.h) when the build has it and
// the shape is a real matrix product, else the Eigen path above (few columns, single rows or
// columns, K == 0 or alpha == 0, non-AVX-512 builds).
// bias (N values, beta 0) is added in the packed products' epilogue, else written to C first.
// float32_only: bfloat16 is not used even under kMedium (gemm_float32, gemm_bias_float32).
void gemm_run(int nt, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
              const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
              int64_t ldc, const float* bias = nullptr, bool float32_only = false) {
  const bool few_columns = !trans_b && N <= detail::kSmallN;
  if (detail::kHaveGemmAvx512 && K > 0 && alpha != 0.0f && !few_columns &&
      detail::gemm_avx512_covers(M, N)) {
    if (!float32_only && bf16_matmul_active()) {
      detail::gemm_bf16(nt, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, bias, C, ldc);
      return;
    }
    detail::gemm_avx512(nt, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, bias, C, ldc);
    return;
  }
  if (bias) {
    for (int64_t i = 0; i < M; ++i) std::copy(bias, bias + N, C + i * ldc);
    beta = 1.0f;
  }
  gemm_threads(nt, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

}  // namespace

void set_matmul_precision(MatmulPrecision precision) {
  g_precision.store(precision, std::memory_order_relaxed);
}

MatmulPrecision matmul_precision() { return g_precision.load(std::memory_order_relaxed); }

bool bf16_matmul_available() { return detail::kHaveGemmBf16; }

bool bf16_matmul_active() {
  return detail::kHaveGemmBf16 && matmul_precision() == MatmulPrecision::kMedium;
}

MatmulPrecision parse_matmul_precision(const std::string& text) {
  if (text == "highest") return MatmulPrecision::kHighest;
  if (text == "medium") return MatmulPrecision::kMedium;
  throw Error("unknown matmul precision '" + text + "' (expected highest or medium)");
}

const char* to_string(MatmulPrecision precision) {
  return precision == MatmulPrecision::kMedium ? "medium" : "highest";
}

namespace {

// The checked entry points: name for the messages; with_bias for gemm_bias / gemm_bias_float32
// (their callers pass beta 0: the bias is added instead).
void gemm_checked(const char* name, bool float32_only, bool trans_a, bool trans_b, int64_t M,
                  int64_t N, int64_t K, float alpha, const float* A, int64_t lda, const float* B,
                  int64_t ldb, float beta, const float* bias, bool with_bias, float* C,
                  int64_t ldc) {
  detail::check_gemm(name, trans_a, trans_b, M, N, K, lda, ldb, ldc);
  if (with_bias) detail::require(bias != nullptr || M == 0 || N == 0, std::string(name) + ": bias is null");
  if (M == 0 || N == 0) return;
  const int nt = detail::threads_for(2.0 * M * N * K, 4.0e6);
  gemm_run(nt, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc, bias, float32_only);
}

}  // namespace

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
          const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
          int64_t ldc) {
  gemm_checked("gemm", false, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, nullptr,
               false, C, ldc);
}

void gemm_bias(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
               const float* A, int64_t lda, const float* B, int64_t ldb, const float* bias,
               float* C, int64_t ldc) {
  gemm_checked("gemm_bias", false, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, 0.0f, bias,
               true, C, ldc);
}

void gemm_float32(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                  const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                  int64_t ldc) {
  gemm_checked("gemm_float32", true, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta,
               nullptr, false, C, ldc);
}

void gemm_bias_float32(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                       const float* A, int64_t lda, const float* B, int64_t ldb, const float* bias,
                       float* C, int64_t ldc) {
  gemm_checked("gemm_bias_float32", true, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, 0.0f,
               bias, true, C, ldc);
}

void gemm_tn_leading_rows(int64_t M, int64_t N, int64_t items, int64_t r, int64_t full,
                          float alpha, const float* A, int64_t lda, const float* B, int64_t ldb,
                          float beta, float* C, int64_t ldc, bool float32_only) {
  const char* name = "gemm_tn_leading_rows";
  detail::require(items >= 0 && r >= 0 && r <= full,
                  std::string(name) + ": " + std::to_string(items) + " groups of " + std::to_string(r) +
                      " stored rows among " + std::to_string(full));
  const int64_t K = items * full;
  detail::check_gemm(name, true, false, M, N, K, lda, ldb, ldc);
  detail::check_gemm(name, true, false, M, N, items * r, lda, ldb, ldc);
  if (M == 0 || N == 0) return;
  // the padded product's path (gemm_run): blocks only on the packed float32 one
  const bool packed_float32 = detail::kHaveGemmAvx512 && K > 0 && r > 0 && alpha != 0.0f &&
                              N > detail::kSmallN && detail::gemm_avx512_covers(M, N) &&
                              (float32_only || !bf16_matmul_active());
  if (!packed_float32) {
    std::vector<float> a(static_cast<size_t>(K * M), 0.0f), b(static_cast<size_t>(K * N), 0.0f);
    for (int64_t g = 0; g < items; ++g)
      for (int64_t i = 0; i < r; ++i) {
        std::copy(A + (g * r + i) * lda, A + (g * r + i) * lda + M, a.data() + (g * full + i) * M);
        std::copy(B + (g * r + i) * ldb, B + (g * r + i) * ldb + N, b.data() + (g * full + i) * N);
      }
    const int nt = detail::threads_for(2.0 * M * N * K, 4.0e6);
    gemm_run(nt, true, false, M, N, K, alpha, a.data(), M, b.data(), N, beta, C, ldc, nullptr, float32_only);
    return;
  }
  // Block [k0, k0 + kc) of the padded K holds the stored rows whose padded index g * full + i
  // falls in it: a contiguous run of the stored rows, since the padded order is theirs.
  const int64_t kc = detail::gemm_avx512_k_block(K);
  auto padded = [&](int64_t s) { return s / r * full + s % r; };
  int64_t s = 0;
  bool first = true;
  while (s < items * r) {
    const int64_t block_end = (padded(s) / kc + 1) * kc;
    int64_t e = s + 1;
    while (e < items * r && padded(e) < block_end) ++e;
    const int nt = detail::threads_for(2.0 * M * N * (e - s), 4.0e6);
    detail::gemm_avx512(nt, true, false, M, N, e - s, alpha, A + s * lda, lda, B + s * ldb, ldb,
                        first ? beta : 1.0f, nullptr, C, ldc);
    first = false;
    s = e;
  }
}

void gemm_serial(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                 const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                 int64_t ldc) {
  detail::check_gemm("gemm_serial", trans_a, trans_b, M, N, K, lda, ldb, ldc);
  if (M == 0 || N == 0) return;
  gemm_run(1, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

void gemm_batched(bool trans_a, bool trans_b, int64_t count, int64_t M, int64_t N, int64_t K,
                  float alpha, const float* A, int64_t lda, int64_t stride_a, const float* B,
                  int64_t ldb, int64_t stride_b, float beta, float* C, int64_t ldc,
                  int64_t stride_c) {
  detail::require(count >= 0, "gemm_batched: negative count " + std::to_string(count));
  detail::check_gemm("gemm_batched", trans_a, trans_b, M, N, K, lda, ldb, ldc);
  if (count == 0 || M == 0 || N == 0) return;
  const double flops = 2.0 * M * N * K;
  const int nt = detail::threads_for(flops * count, 4.0e6);
  // Many matrices: one serial product per matrix, split statically across threads (the same
  // thread count always gives the same result). Few: Eigen's parallel product for each.
  if (nt > 1 && count >= 2 * nt) {
#pragma omp parallel for num_threads(nt) schedule(static)
    for (int64_t i = 0; i < count; ++i)
      gemm_run(1, trans_a, trans_b, M, N, K, alpha, A + i * stride_a, lda, B + i * stride_b, ldb,
               beta, C + i * stride_c, ldc);
    return;
  }
  const int inner = std::min(nt, detail::threads_for(flops, 4.0e6));
  for (int64_t i = 0; i < count; ++i)
    gemm_run(inner, trans_a, trans_b, M, N, K, alpha, A + i * stride_a, lda, B + i * stride_b,
             ldb, beta, C + i * stride_c, ldc);
}

}  // namespace ipress::kernels
