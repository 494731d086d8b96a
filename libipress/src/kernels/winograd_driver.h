#pragma once
// The blocked, threaded driver both Winograd forms share (private to libipress/src/kernels):
// F(2x2, 3x3) in winograd.cpp and F(4x4, 3x3) in winograd_4x4.cpp. A form F supplies its tile and
// its transforms:
//   static constexpr int64_t kTile;   the output tile (kTile x kTile)
//   static constexpr int kPositions;  its (kTile + 2)^2 tile positions xi
//   static void transform_weights(s, weight, u, nt)             U[xi] (k, c) of every filter
//   static int64_t input_scratch(cols)                          floats of the scratch below
//   static void transform_input_block(s, b, x, ci, r0, r1, scratch, v, xs)
//                                                               V of channel ci, tile rows [r0, r1)
//   static int64_t output_scratch(tw)                           floats of the scratch below
//   static void transform_output_row(s, m, xs, bias, n, ko, ty, tw, rows, y)
//                                                               Y of one tile row of channel ko
//   static void transform_output_grad_block(s, b, dy, ko, r0, r1, scratch, dm, xs)
//                                                               dM of channel ko (input_scratch)
//   static void weight_grad_from_sums(s, du, dweight, nt)       dweight = G^T dU G
// Per block of tile rows: V[xi][c][column], the products M[xi] (k, columns) = U[xi] (k, c) x V[xi]
// (c, columns), then Y. Blocks are sized so that V and M stay in L2 and depend on the shape alone;
// each output is computed the same way on any thread, so the forward's bits do not depend on the
// thread count. The weight gradient sums its blocks per thread (fixed for a thread count).
#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "ipress/kernels/gemm.h"
#include "parallel.h"
#include "parallel_sum.h"
#include "winograd.h"
#include "workspace.h"

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace ipress::kernels::detail::winograd {

#if defined(__AVX512F__)
/// The lanes l < 16 for which first + l lies inside a row of w values (0 if none does).
inline __mmask16 row_window_mask(int64_t first, int64_t w) {
  const int64_t lo = std::max<int64_t>(0, -first), hi = std::min<int64_t>(16, w - first);
  return hi <= lo ? static_cast<__mmask16>(0) : static_cast<__mmask16>(((1u << (hi - lo)) - 1u) << lo);
}

/// row[first + l] on the lanes of mask (row_window_mask(first, w)), zero elsewhere. The address of
/// lane 0 may lie before the row: only the unmasked lanes are read.
inline __m512 load_row_window(const float* row, int64_t first, __mmask16 mask) {
  if (!mask) return _mm512_setzero_ps();
  const float* base = reinterpret_cast<const float*>(reinterpret_cast<std::uintptr_t>(row) +
                                                     static_cast<std::uintptr_t>(first * 4));
  return _mm512_maskz_loadu_ps(mask, base);
}
#endif

constexpr int64_t kBlockFloats = 256 * 1024;  // V and M of one block (1 MiB): L2
// The weight gradient adds each block's products into the (k, c) sums: larger blocks (in L3) read
// and write those sums fewer times.
constexpr int64_t kWeightGradBlockFloats = 1024 * 1024;
constexpr int64_t kMinBlockTiles = 64;  // narrower products lose more to packing

template <class F>
WinogradBlocks plan(const WinogradShape& s, int64_t budget_floats) {
  return plan_winograd_blocks(s, F::kTile, budget_floats, kMinBlockTiles);
}

// One block of tile rows [r0, r1): inner threads for its transforms and products (1 when the
// blocks themselves run in parallel).
template <class F>
void run_block(const WinogradShape& s, const WinogradBlocks& b, const float* x, const float* u, const float* bias,
               int64_t r0, int64_t r1, float* y, int inner) {
  const int64_t span = b.tw + 1, cols = (r1 - r0) * span;
  float* v = workspace(Slot::kCol, static_cast<std::size_t>(F::kPositions * s.c * cols));
  float* m = workspace(Slot::kTemp, static_cast<std::size_t>(F::kPositions * s.k * cols));
  const int64_t xs_v = s.c * cols, xs_m = s.k * cols;
  parallel_for(inner, s.c, [&](int64_t ci) {
    float* scratch = workspace(Slot::kGrad, static_cast<std::size_t>(F::input_scratch(cols)));
    F::transform_input_block(s, b, x, ci, r0, r1, scratch, v + ci * cols, xs_v);
  });
  const int64_t kc = s.k * s.c;
  if (inner > 1) {
#pragma omp parallel for num_threads(inner) schedule(static)
    for (int xi = 0; xi < F::kPositions; ++xi)
      gemm_serial(false, false, s.k, cols, s.c, 1.0f, u + xi * kc, s.c, v + xi * xs_v, cols, 0.0f,
                  m + xi * xs_m, cols);
  } else {
    for (int xi = 0; xi < F::kPositions; ++xi)
      gemm_serial(false, false, s.k, cols, s.c, 1.0f, u + xi * kc, s.c, v + xi * xs_v, cols, 0.0f,
                  m + xi * xs_m, cols);
  }
  parallel_for(inner, s.k, [&](int64_t ko) {
    float* rows = workspace(Slot::kGrad, static_cast<std::size_t>(F::output_scratch(b.tw)));
    const float bv = bias ? bias[ko] : 0.0f;
    for (int64_t r = r0; r < r1; ++r)
      F::transform_output_row(s, m + ko * cols + (r - r0) * span, xs_m, bv, r / b.th, ko, r % b.th, b.tw, rows, y);
  });
}

/// y = conv(x, weight) + bias (winograd.h's contract).
template <class F>
void forward(const WinogradShape& s, const float* x, const float* weight, const float* bias, float* y) {
  const WinogradBlocks b = plan<F>(s, kBlockFloats);
  const double flops = 2.0 * F::kPositions * s.k * s.c * double(b.rows * b.tw);
  const int nt = threads_for(flops, 4.0e6);
  float* u = workspace(Slot::kTransform, static_cast<std::size_t>(F::kPositions * s.k * s.c));
  F::transform_weights(s, weight, u, nt);
  if (nt > 1 && b.count >= 2 * nt) {
    // Blocks write disjoint tile rows, each computed the same way on any thread (dynamic
    // scheduling: a thread that keeps its core takes over blocks from one that lost it).
#pragma omp parallel for num_threads(nt) schedule(dynamic, 1)
    for (int64_t bi = 0; bi < b.count; ++bi)
      run_block<F>(s, b, x, u, bias, bi * b.per_block, std::min(b.rows, (bi + 1) * b.per_block), y, 1);
    return;
  }
  for (int64_t bi = 0; bi < b.count; ++bi)
    run_block<F>(s, b, x, u, bias, bi * b.per_block, std::min(b.rows, (bi + 1) * b.per_block), y, nt);
}

/// dweight of the same convolution for the output gradient dy (winograd.h's contract).
template <class F>
void weight_grad(const WinogradShape& s, const float* x, const float* dy, float* dweight) {
  const WinogradBlocks b = plan<F>(s, kWeightGradBlockFloats);
  const double flops = 2.0 * F::kPositions * s.k * s.c * double(b.rows * (b.tw + 1));
  const int nt = threads_for(flops, 4.0e6);
  const int64_t kc = s.k * s.c, span = b.tw + 1;
  float* du = workspace(Slot::kTransform, static_cast<std::size_t>(F::kPositions * kc));
  // Each thread sums its contiguous run of blocks in block order, the threads' sums are added in
  // thread order (parallel_sum): fixed for a thread count.
  parallel_sum(nt, b.count, du, F::kPositions * kc, [&](int64_t bi, float* part, bool first) {
    const int64_t r0 = bi * b.per_block, r1 = std::min(b.rows, r0 + b.per_block), cols = (r1 - r0) * span;
    float* v = workspace(Slot::kCol, static_cast<std::size_t>(F::kPositions * s.c * cols));
    float* dm = workspace(Slot::kTemp, static_cast<std::size_t>(F::kPositions * s.k * cols));
    float* scratch = workspace(Slot::kGrad, static_cast<std::size_t>(F::input_scratch(cols)));
    for (int64_t ci = 0; ci < s.c; ++ci)
      F::transform_input_block(s, b, x, ci, r0, r1, scratch, v + ci * cols, s.c * cols);
    for (int64_t ko = 0; ko < s.k; ++ko)
      F::transform_output_grad_block(s, b, dy, ko, r0, r1, scratch, dm + ko * cols, s.k * cols);
    for (int xi = 0; xi < F::kPositions; ++xi)
      gemm_serial(false, true, s.k, s.c, cols, 1.0f, dm + xi * s.k * cols, cols, v + xi * s.c * cols, cols,
                  first ? 0.0f : 1.0f, part + xi * kc, s.c);
  });
  F::weight_grad_from_sums(s, du, dweight, nt);
}

}  // namespace ipress::kernels::detail::winograd
