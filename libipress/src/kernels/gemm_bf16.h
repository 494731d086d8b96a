#pragma once
// Packed-panel GEMM with bfloat16 inputs and float32 accumulation (private to
// libipress/src/kernels; used by gemm.cpp at MatmulPrecision::kMedium when the build targets
// AVX512_BF16). C (M,N) = alpha * op(A) * op(B) + beta * C as gemm_avx512.h, except that op(A)
// and op(B) are rounded to bfloat16 (round to nearest even) while they are packed; products and
// sums are float32 (VDPBF16PS: two products per lane and step, added to the accumulator). The
// blocking, threading and determinism are gemm_blocking.h's (results do not depend on the thread
// count). Packed panels hold k pairs: a B panel is, per pair, 32 columns x (op(B)(2p, j),
// op(B)(2p+1, j)) and an A panel 14 rows x (op(A)(i, 2p), op(A)(i, 2p+1)); odd depths are padded
// with zero.
#include <cstdint>

namespace ipress::kernels::detail {

#if defined(__AVX512F__) && defined(__AVX512BF16__)
constexpr bool kHaveGemmBf16 = true;
#else
constexpr bool kHaveGemmBf16 = false;
#endif

/// The product on nt threads (nt == 1: the calling thread only). Precondition as gemm_avx512:
/// gemm_avx512_covers(M, N) and K >= 1. Never called when kHaveGemmBf16 is false.
void gemm_bf16(int nt, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
               const float* A, int64_t lda, const float* B, int64_t ldb, float beta,
               const float* bias, float* C, int64_t ldc);

/// gemm_avx512_rows (gemm_avx512.h) with bfloat16 panels: op(B)'s rows (or, if trans_b, its
/// columns) read from B + offset[k].
void gemm_bf16_rows(int nt, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                    const float* A, int64_t lda, const float* B, const int64_t* offset,
                    float beta, float* C, int64_t ldc);

}  // namespace ipress::kernels::detail
