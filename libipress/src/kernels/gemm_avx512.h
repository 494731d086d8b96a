#pragma once
// Packed-panel SGEMM with an AVX-512 register-blocked micro-kernel (private to
// libipress/src/kernels; used by gemm.cpp when the build targets AVX-512, Eigen otherwise).
//   C (M,N) = alpha * op(A) * op(B) + beta * C, row-major, strides in elements, the arguments
//   already checked (M, N, K >= 1, strides valid); C not read when beta == 0.
// Method (BLIS-style): K is cut into blocks of <= kKC depth, C's columns into blocks of <= kNC;
// op(B)'s (kc x nc) block is packed into 32-column panels, op(A)'s (mc x kc) block into 14-row
// panels (zero-padded edges), and a 14x32 micro-kernel (28 zmm accumulators, A broadcast,
// two B vectors per k) updates C tile by tile. Edge tiles use the same k order (fewer rows,
// masked columns), and the K blocking depends on K alone, so every C element is the same
// float sum in the same order whatever the thread count or tile position: results are identical
// for any thread count. Products with few rows (M <= 96; IPRESS_GEMM_DIRECT_MAX_M sets the
// bound, 0 turns it off, for benchmarks) read an untransposed op(B) in place instead of packing
// it (a packed B block would be reused by only M rows): the same sums, the same bits.
// Threads (nt >= 1, OpenMP) split C's larger dimension into contiguous blocks, each thread
// packing its own panels (no barriers, no shared scratch).
#include <cstdint>

namespace ipress::kernels::detail {

#if defined(__AVX512F__)
constexpr bool kHaveGemmAvx512 = true;
#else
constexpr bool kHaveGemmAvx512 = false;
#endif

/// The most rows (M) for which the products read an untransposed op(B) in place instead of
/// packing it (InPlaceB in gemm_blocking.h): 96, or IPRESS_GEMM_DIRECT_MAX_M (benchmarks; 0
/// turns it off; anything but an integer >= 0 throws ipress::Error naming the variable). 0 on
/// builds without AVX-512.
int64_t gemm_direct_max_m();

/// True when gemm_avx512 handles this shape (AVX-512 build, M >= 2 and N >= 2: single rows or
/// columns are matrix-vector products, left to Eigen's GEMV).
bool gemm_avx512_covers(int64_t M, int64_t N);

/// The depth of the K blocks gemm_avx512 (and gemm_avx512_rows) sums a K-deep product in: C is
/// the sum, in order, of the blocks' sums, each summed from zero in k order. 0 on builds without
/// AVX-512.
int64_t gemm_avx512_k_block(int64_t K);

/// The product on nt threads (nt == 1: the calling thread only, safe inside a parallel region).
/// Precondition: gemm_avx512_covers(M, N) and K >= 1.
/// bias: nullptr, or N values added to C's columns (beta must be 0).
void gemm_avx512(int nt, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K,
                 float alpha, const float* A, int64_t lda, const float* B, int64_t ldb,
                 float beta, const float* bias, float* C, int64_t ldc);

/// C (M, N) = alpha * A (M, K, row-major, row stride lda) * op(B) + beta * C with op(B) given by
/// offsets into B: untransposed, row k of op(B) is the N floats at B + offset[k]; transposed
/// (trans_b), column j of op(B) is the K floats at B + offset[j]. Rows may overlap (a
/// convolution's column matrix read from a padded image, see conv.cpp). Same blocking, k order
/// and threading as gemm_avx512. Requires M, N, K >= 1.
void gemm_avx512_rows(int nt, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                      const float* A, int64_t lda, const float* B, const int64_t* offset,
                      float beta, float* C, int64_t ldc);

}  // namespace ipress::kernels::detail
