#pragma once
// Single-precision matrix products on raw row-major buffers (on AVX-512 builds a packed-panel
// GEMM of our own, libipress/src/kernels/gemm_avx512.h; Eigen for the rest and as the fallback).
//   C (M,N) = alpha * op(A) * op(B) + beta * C
// op(A) is (M,K): A is (M,K) row-major with row stride lda, or (K,M) if trans_a.
// op(B) is (K,N): B is (K,N) with row stride ldb, or (N,K) if trans_b.
// As in BLAS, C is not read when beta == 0 (so it may hold garbage or NaN).
// Strides are in elements; lda >= number of columns of the stored A (likewise ldb, ldc).
// C must not alias A or B. Bad sizes or strides throw ipress::Error.
// Threads: ipress::num_threads() (1 inside an OpenMP parallel region). On AVX-512 builds the
// result does not depend on the thread count (same blocking and k order for every C element).
// Precision: matmul_precision() (process-wide, as torch.set_float32_matmul_precision): kHighest
// computes in float32; kMedium lets the packed products (M, N >= 2 and not the few-columns path)
// round op(A) and op(B) to bfloat16 and accumulate in float32 (2x the multiply rate of float32
// FMA on AVX512_BF16 CPUs; about 3 significant digits per product). Without AVX512_BF16,
// kMedium computes as kHighest.
#include <cstdint>
#include <string>

#include "ipress/kernels/setting_scope.h"

namespace ipress::kernels {

enum class MatmulPrecision { kHighest, kMedium };

void set_matmul_precision(MatmulPrecision precision);
MatmulPrecision matmul_precision();
/// True when kMedium really uses bfloat16 (the build targets AVX512_BF16).
bool bf16_matmul_available();
/// True when the packed products run in bfloat16 now (kMedium and bf16_matmul_available()).
bool bf16_matmul_active();
/// "highest" or "medium"; anything else throws ipress::Error naming the text.
MatmulPrecision parse_matmul_precision(const std::string& text);
const char* to_string(MatmulPrecision precision);

/// Sets the precision for its lifetime and restores the previous one (tests, benchmarks).
using MatmulPrecisionScope = SettingScope<MatmulPrecision, matmul_precision, set_matmul_precision>;

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
          const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
          int64_t ldc);
/// C (M,N) = alpha * op(A) * op(B) + bias, bias (N values) added to every row: the bits of C
/// filled with the bias rows and gemm with beta = 1, in one pass over C (the packed products
/// add it as they store each tile).
void gemm_bias(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
               const float* A, int64_t lda, const float* B, int64_t ldb, const float* bias,
               float* C, int64_t ldc);
/// gemm and gemm_bias in float32 whatever matmul_precision() is: for the layers a model keeps in
/// float32 under kMedium (nn::LinearOptions::float32). The same bits as gemm / gemm_bias at kHighest.
void gemm_float32(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                  const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                  int64_t ldc);
void gemm_bias_float32(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                       const float* A, int64_t lda, const float* B, int64_t ldb, const float* bias,
                       float* C, int64_t ldc);
/// count independent gemms; matrix i uses A + i*stride_a, B + i*stride_b, C + i*stride_c.
void gemm_batched(bool trans_a, bool trans_b, int64_t count, int64_t M, int64_t N, int64_t K,
                  float alpha, const float* A, int64_t lda, int64_t stride_a, const float* B,
                  int64_t ldb, int64_t stride_b, float beta, float* C, int64_t ldc,
                  int64_t stride_c);

/// C (M,N) = alpha * A^T B + beta * C, summed over a K of `items` groups of `full` rows of which
/// only each group's first r are stored: A holds items * r rows of M floats (row stride lda), B
/// items * r rows of N (ldb), and the other rows are zero. The bits of gemm(true, false, M, N,
/// items * full, ...) (gemm_float32 if float32_only) on the zero-padded matrices, without their
/// zero rows where the product sums K in fixed blocks (the packed float32 products: each block is
/// summed from zero in k order and added to C, and a zero row adds an exact zero, so each block is
/// summed over its stored rows alone, one beta = 1 product per block); elsewhere (bfloat16, Eigen)
/// on padded copies. For the weight gradient of a layer that runs on a few rows of each item
/// (linear_leading_rows).
void gemm_tn_leading_rows(int64_t M, int64_t N, int64_t items, int64_t r, int64_t full,
                          float alpha, const float* A, int64_t lda, const float* B, int64_t ldb,
                          float beta, float* C, int64_t ldc, bool float32_only = false);

/// Single-threaded gemm for use inside a caller's own parallel region (no nested threading).
void gemm_serial(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                 const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                 int64_t ldc);

}  // namespace ipress::kernels
