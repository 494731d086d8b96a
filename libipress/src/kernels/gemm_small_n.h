#pragma once
// GEMM for outputs with few columns (private to libipress/src/kernels): C (M, N <= 16) =
// alpha * op(A) * B + beta * C with B (K, N) row-major (not transposed), A (M, K) or, if
// trans_a, (K, M); strides in elements. This is the shape of a batch-1 1-D convolution
// (N = sequence length 4..16: weight x im2col columns) and of a transposed convolution.
// Not transposed (conv1d: A = weight (Cout, Cin*K)): B is copied transposed (N x K, small) and
// each C element is a dot product streaming A's row and B's column along k. Transposed
// (conv-transpose: A = weight (Cin, Cout*K)): 16 consecutive m form one vector, B broadcast.
// Each C element's sum runs in a fixed order that does not depend on how callers split M across
// threads, so results are thread-count independent.
// Covered: N <= 16 transposed, N <= 8 not transposed (measured, see the .cpp).
// Returns false (and does nothing) when the shape is not covered or the CPU build lacks AVX-512.
#include <cstdint>

namespace ipress::kernels::detail {

constexpr int64_t kSmallN = 16;

bool gemm_small_n(bool trans_a, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
                  int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc);

}  // namespace ipress::kernels::detail
