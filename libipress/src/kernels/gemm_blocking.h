#pragma once
// The blocked, threaded driver shared by the packed AVX-512 GEMMs (private to
// libipress/src/kernels): float32 (gemm_avx512.cpp) and bfloat16-input (gemm_bf16.cpp).
// A Panels type P supplies the element type of its packed panels, the block sizes, the packers
// and the micro-kernels:
//   using Packed; kMR, kNR (micro-tile), kKC (max K-block depth), kKStep (K blocks are a
//   multiple of it deep, but the last), kMC, kNC;
//   static int64_t depth(int64_t kc)   packed k steps of a kc-deep block (kc, or pairs);
//   static void pack_a(trans_a, mc, kc, src, lda, Packed* dst)   kMR-row panels;
//   static void pack_rows(kc, nc, row, Packed* dst)   kNR-column panels of op(B) rows k < kc
//     starting at row(k) (nc floats each);
//   static void pack_columns(kc, nc, column, Packed* dst)   the same panels of op(B) columns
//     j < nc starting at column(j) (kc floats each);
//   static void kernel(mr, kc, const Packed* a, const Packed* b, float* c, ldc, nr, alpha, beta,
//                      bias)   store_tile's epilogue;
//   kDirectB: whether op(B) can be read in place (InPlaceB), and then
//   static void kernel_direct(mr, kc, const Packed* a, const float* const* brow, col, c, ldc,
//                             nr, alpha, beta, bias)   k's values at brow[k] + col;
//   kInPlaceA: whether an untransposed A can be read in place (with a packed B), and then
//   static void kernel_rows_a(mr, kc, const float* a, lda, const Packed* b, c, ldc, nr, alpha,
//                             beta, bias)   row i's k values from a + i * lda.
// bias (optional, N values, with beta == 0): C = alpha * op(A) op(B) + bias[j] on column j, added
// in the first K block's epilogue, the value of filling C with the bias and running beta = 1.
// Determinism: the K blocks depend on K alone and every C element is summed in the same k order
// whatever the tile position or thread count, so results do not depend on the thread count.
#include <omp.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "gemm_avx512.h"
#include "workspace.h"

#if defined(__AVX512F__)
#include <immintrin.h>
// GCC 12's unpack/shuffle intrinsics start from _mm512_undefined_ps(), which -Wmaybe-uninitialized
// reports once they are inlined into transpose16 (a known false positive of the headers).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

namespace ipress::kernels::detail {

inline int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }

/// Mask of the first n of 16 lanes (n clamped to [0, 16]).
inline __mmask16 lanes(int64_t n) {
  return n >= 16 ? static_cast<__mmask16>(0xFFFF)
                 : n <= 0 ? static_cast<__mmask16>(0) : static_cast<__mmask16>((1u << n) - 1u);
}

/// 64-byte aligned per-thread scratch of n elements (grows only); slot 0 or 1.
template <class T>
T* scratch(int slot, std::size_t n) {
  static_assert(sizeof(T) == 4, "scratch holds 32-bit elements");
  thread_local std::vector<T> buffers[2];
  return line_aligned(buffers[slot], n);
}

/// r[c] lane i becomes r[i] lane c: a 16x16 block of 32-bit elements transposed in registers
/// (unpack within 128-bit lanes, then 128-bit lane shuffles).
inline __attribute__((always_inline)) void transpose16_regs(__m512 r[16]) {
  __m512 a[16];
#pragma GCC unroll 8
  for (int i = 0; i < 8; ++i) {  // a[2i], a[2i+1]: rows 2i, 2i+1 interleaved (cols 0,1 / 2,3)
    a[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    a[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
#pragma GCC unroll 4
  for (int i = 0; i < 4; ++i) {  // r[4i+j]: column 4L+j of rows 4i..4i+3 in 128-bit lane L
    r[4 * i + 0] = _mm512_shuffle_ps(a[4 * i], a[4 * i + 2], 0x44);
    r[4 * i + 1] = _mm512_shuffle_ps(a[4 * i], a[4 * i + 2], 0xEE);
    r[4 * i + 2] = _mm512_shuffle_ps(a[4 * i + 1], a[4 * i + 3], 0x44);
    r[4 * i + 3] = _mm512_shuffle_ps(a[4 * i + 1], a[4 * i + 3], 0xEE);
  }
  __m512 out[16];
#pragma GCC unroll 4
  for (int j = 0; j < 4; ++j) {  // gather lane L of r[j], r[4+j], r[8+j], r[12+j]
    const __m512 c0 = _mm512_shuffle_f32x4(r[j], r[4 + j], 0x88);
    const __m512 c1 = _mm512_shuffle_f32x4(r[j], r[4 + j], 0xDD);
    const __m512 c2 = _mm512_shuffle_f32x4(r[8 + j], r[12 + j], 0x88);
    const __m512 c3 = _mm512_shuffle_f32x4(r[8 + j], r[12 + j], 0xDD);
    out[j] = _mm512_shuffle_f32x4(c0, c2, 0x88);
    out[8 + j] = _mm512_shuffle_f32x4(c0, c2, 0xDD);
    out[4 + j] = _mm512_shuffle_f32x4(c1, c3, 0x88);
    out[12 + j] = _mm512_shuffle_f32x4(c1, c3, 0xDD);
  }
#pragma GCC unroll 16
  for (int i = 0; i < 16; ++i) r[i] = out[i];
}

/// out[c] = (src[0 * ld + c], ..., src[15 * ld + c]) for c < 16; only rows r < nrows and
/// columns c < ncols are read, the rest is zero.
inline __attribute__((always_inline)) void transpose16(const float* src, int64_t ld,
                                                      int64_t nrows, int64_t ncols,
                                                      __m512 out[16]) {
  const __mmask16 m = lanes(ncols);
#pragma GCC unroll 16
  for (int i = 0; i < 16; ++i)
    out[i] = i < nrows ? _mm512_maskz_loadu_ps(m, src + i * ld) : _mm512_setzero_ps();
  transpose16_regs(out);
}

/// The micro-tile's prologue: zeroed accumulators, and C's tile (read or written only after the
/// k loop) fetched meanwhile.
template <int R>
inline __attribute__((always_inline)) void start_tile(__m512 acc0[R], __m512 acc1[R],
                                                      const float* c, int64_t ldc) {
#pragma GCC unroll 14
  for (int i = 0; i < R; ++i) {
    acc0[i] = acc1[i] = _mm512_setzero_ps();
    _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc + 31), _MM_HINT_T0);
  }
}

/// The micro-tile's epilogue: C[i, j] = alpha * acc + beta * C[i, j] (+ bias[j] if bias, with
/// beta == 0) for i < R, j < nr <= 32, acc0/acc1 = columns 0-15 / 16-31 (C not read when
/// beta == 0).
template <int R>
inline __attribute__((always_inline)) void store_tile(const __m512 acc0[R], const __m512 acc1[R],
                                                      float* c, int64_t ldc, int64_t nr,
                                                      float alpha, float beta,
                                                      const float* bias) {
  const __m512 va = _mm512_set1_ps(alpha), vb = _mm512_set1_ps(beta);
  const __mmask16 m0 = lanes(nr), m1 = lanes(nr - 16);
  const __m512 bias0 = bias ? _mm512_maskz_loadu_ps(m0, bias) : _mm512_setzero_ps();
  const __m512 bias1 = bias ? _mm512_maskz_loadu_ps(m1, bias + 16) : _mm512_setzero_ps();
  const __m512 one = _mm512_set1_ps(1.0f);
#pragma GCC unroll 14
  for (int i = 0; i < R; ++i) {
    float* ci = c + i * ldc;
    __m512 r0 = _mm512_mul_ps(va, acc0[i]), r1 = _mm512_mul_ps(va, acc1[i]);
    if (bias) {  // as beta = 1 on C holding the bias (a plain add could be contracted with the mul)
      r0 = _mm512_fmadd_ps(one, bias0, r0);
      r1 = _mm512_fmadd_ps(one, bias1, r1);
    }
    if (nr == 32) {
      if (beta != 0.0f) {
        r0 = _mm512_fmadd_ps(vb, _mm512_loadu_ps(ci), r0);
        r1 = _mm512_fmadd_ps(vb, _mm512_loadu_ps(ci + 16), r1);
      }
      _mm512_storeu_ps(ci, r0);
      _mm512_storeu_ps(ci + 16, r1);
    } else {
      if (beta != 0.0f) {
        r0 = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m0, ci), r0);
        r1 = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m1, ci + 16), r1);
      }
      _mm512_mask_storeu_ps(ci, m0, r0);
      _mm512_mask_storeu_ps(ci + 16, m1, r1);
    }
  }
}

/// Whether the micro-kernel reads an untransposed A's rows in place instead of a packed A panel.
/// The broadcasts take each row's k values from its own cache lines, which is as fast as the
/// packed panel (1344 x 192 x 256 in 336-row blocks, 1 thread: 229-236 GFLOP/s either way) and
/// saves the packing (6.5 % of a fine-tuning step's samples). But when the row stride is a
/// multiple of 4 KiB the 14 rows fall into the same L1 sets and evict each other (lda 1024-4096
/// floats: 7-13 % slower), so those keep the packed panel. A transposed A packs cheaply (each k's
/// 14 values are contiguous) and is always packed.
inline bool a_in_place_pays(bool trans_a, int64_t lda) { return !trans_a && lda % 1024 != 0; }

/// The depth of the K blocks a K-deep product is summed in (balanced, at most P::kKC, a multiple
/// of P::kKStep but the last): each block's sum starts from zero and is then added to C.
template <class P>
int64_t k_block_depth(int64_t K) {
  return ceil_div(ceil_div(K, ceil_div(K, P::kKC)), P::kKStep) * P::kKStep;
}

/// The serial product on rows [m0, m1) x columns [n0, n1) of C, with op(B)'s (kc x nc) blocks
/// from b: b.reserve(kc_max, nc_max) once, then per block b.load(kc, nc, pc, jc) and, per
/// micro-tile, b.kernel(mr, kd, a, jr, c, ldc, nr, alpha, beta, bias) (P::kernel on its panel).
template <class P, class BSource>
void gemm_block_with(bool trans_a, int64_t m0, int64_t m1, int64_t n0, int64_t n1, int64_t K,
                     float alpha, const float* A, int64_t lda, BSource& b, float beta,
                     const float* bias, float* C, int64_t ldc) {
  // K blocks depend on K only (balanced depth <= kKC): the per-element sum order is fixed.
  const int64_t kc_max = k_block_depth<P>(K);
  const int64_t rows = m1 - m0;
  const int64_t mc_max = std::min(ceil_div(ceil_div(rows, ceil_div(rows, P::kMC)), P::kMR) * P::kMR,
                                  ceil_div(rows, P::kMR) * P::kMR);
  const int64_t cols = n1 - n0;
  const int64_t nc_max = ceil_div(ceil_div(cols, ceil_div(cols, P::kNC)), P::kNR) * P::kNR;
  using T = typename P::Packed;
  b.reserve(kc_max, nc_max);
  const bool a_in_place = BSource::kReadsAInPlace && a_in_place_pays(trans_a, lda);
  T* ap = a_in_place ? nullptr
                     : scratch<T>(1, static_cast<std::size_t>(P::depth(kc_max) * mc_max));
  for (int64_t jc = n0; jc < n1; jc += nc_max) {
    const int64_t nc = std::min(nc_max, n1 - jc);
    for (int64_t pc = 0; pc < K; pc += kc_max) {
      const int64_t kc = std::min(kc_max, K - pc), kd = P::depth(kc);
      const float beta_k = pc == 0 ? beta : 1.0f;
      const float* bias_k = pc == 0 && bias ? bias + jc : nullptr;
      b.load(kc, nc, pc, jc);
      for (int64_t ic = m0; ic < m1; ic += mc_max) {
        const int64_t mc = std::min(mc_max, m1 - ic);
        if (!a_in_place)
          P::pack_a(trans_a, mc, kc, trans_a ? A + pc * lda + ic : A + ic * lda + pc, lda, ap);
        for (int64_t jr = 0; jr < nc; jr += P::kNR) {
          const int64_t nr = std::min<int64_t>(P::kNR, nc - jr);
          for (int64_t ir = 0; ir < mc; ir += P::kMR) {
            const int mr = static_cast<int>(std::min<int64_t>(P::kMR, mc - ir));
            float* c = C + (ic + ir) * ldc + jc + jr;
            const float* bias_r = bias_k ? bias_k + jr : nullptr;
            if constexpr (BSource::kReadsAInPlace) {
              if (a_in_place) {
                b.kernel_rows_a(mr, kd, A + (ic + ir) * lda + pc, lda, jr, c, ldc, nr, alpha,
                                beta_k, bias_r);
                continue;
              }
            }
            b.kernel(mr, kd, ap + ir * kd, jr, c, ldc, nr, alpha, beta_k, bias_r);
          }
        }
      }
    }
  }
}

/// op(B) packed: pack_b(kc, nc, pc, jc, dst) packs op(B) rows [pc, pc + kc) x columns
/// [jc, jc + nc) into P's kNR-column panels. kernel_rows_a is instantiated only when
/// P::kInPlaceA (gemm_block_with calls it under that constant).
template <class P, class PackB>
struct PackedB {
  static constexpr bool kReadsAInPlace = P::kInPlaceA;
  const PackB& pack_b;
  typename P::Packed* bp = nullptr;
  void reserve(int64_t kc_max, int64_t nc_max) {
    bp = scratch<typename P::Packed>(0, static_cast<std::size_t>(P::depth(kc_max) * nc_max));
  }
  void load(int64_t kc, int64_t nc, int64_t pc, int64_t jc) { pack_b(kc, nc, pc, jc, bp); }
  void kernel(int mr, int64_t kd, const typename P::Packed* a, int64_t jr, float* c, int64_t ldc,
              int64_t nr, float alpha, float beta, const float* bias) const {
    P::kernel(mr, kd, a, bp + jr * kd, c, ldc, nr, alpha, beta, bias);
  }
  void kernel_rows_a(int mr, int64_t kd, const float* a, int64_t lda, int64_t jr, float* c,
                     int64_t ldc, int64_t nr, float alpha, float beta, const float* bias) const {
    P::kernel_rows_a(mr, kd, a, lda, bp + jr * kd, c, ldc, nr, alpha, beta, bias);
  }
};

/// op(B) read in place: row k of op(B) starts at start(k) (N contiguous floats), so a block is
/// not packed; P::kernel_direct loads each k's 32 floats from there. The blocking, the k order
/// and the epilogue are the packed product's, so C is the same bit for bit. Pays when M is
/// small: a packed B block is reused by only M rows, so packing it costs a third of the product
/// at M = 64 (conv forwards with few output channels).
template <class P, class Start>
struct InPlaceB {
  static constexpr bool kReadsAInPlace = false;  // (few rows: packing A is cheap there)
  const Start& start;
  std::vector<const float*>* rows = nullptr;
  void reserve(int64_t kc_max, int64_t) {
    thread_local std::vector<const float*> starts;
    starts.resize(static_cast<std::size_t>(kc_max));
    rows = &starts;
  }
  void load(int64_t kc, int64_t, int64_t pc, int64_t jc) {
    for (int64_t k = 0; k < kc; ++k) (*rows)[static_cast<std::size_t>(k)] = start(pc + k) + jc;
  }
  void kernel(int mr, int64_t kc, const float* a, int64_t jr, float* c, int64_t ldc, int64_t nr,
              float alpha, float beta, const float* bias) const {
    P::kernel_direct(mr, kc, a, rows->data(), jr, c, ldc, nr, alpha, beta, bias);
  }
};

/// The serial product with op(B) from pack_b (PackedB).
template <class P, class PackB>
void gemm_block(bool trans_a, int64_t m0, int64_t m1, int64_t n0, int64_t n1, int64_t K,
                float alpha, const float* A, int64_t lda, const PackB& pack_b, float beta,
                const float* bias, float* C, int64_t ldc) {
  PackedB<P, PackB> b{pack_b};
  gemm_block_with<P>(trans_a, m0, m1, n0, n1, K, alpha, A, lda, b, beta, bias, C, ldc);
}

/// The product on nt threads: C's larger dimension split (edges on whole micro-tiles) into one
/// contiguous block per thread, each packing its own panels (no barriers, no shared scratch).
/// block(m0, m1, n0, n1) runs the serial product on that part of C (gemm_block or
/// gemm_block_with an in-place B; called concurrently, so its operands must only be read).
template <class P, class Block>
void gemm_threaded_split(int nt, int64_t M, int64_t N, const Block& block) {
  const bool split_n = N >= M;
  const int64_t extent = split_n ? N : M, unit = split_n ? P::kNR : P::kMR;
  nt = static_cast<int>(std::min<int64_t>(nt, ceil_div(extent, unit)));
  if (nt <= 1) {
    block(0, M, 0, N);
    return;
  }
#pragma omp parallel num_threads(nt)
  {
    const int t = omp_get_thread_num(), T = omp_get_num_threads();
    const int64_t units = ceil_div(extent, unit);
    const int64_t e0 = std::min(extent, units * t / T * unit);
    const int64_t e1 = t == T - 1 ? extent : std::min(extent, units * (t + 1) / T * unit);
    if (e1 > e0) {
      if (split_n)
        block(0, M, e0, e1);
      else
        block(e0, e1, 0, N);
    }
  }
}

/// gemm_threaded_split with op(B) from pack_b (see gemm_block).
template <class P, class PackB>
void gemm_threaded_packed(int nt, bool trans_a, int64_t M, int64_t N, int64_t K, float alpha,
                          const float* A, int64_t lda, const PackB& pack_b, float beta,
                          const float* bias, float* C, int64_t ldc) {
  gemm_threaded_split<P>(nt, M, N, [&](int64_t m0, int64_t m1, int64_t n0, int64_t n1) {
    gemm_block<P>(trans_a, m0, m1, n0, n1, K, alpha, A, lda, pack_b, beta, bias, C, ldc);
  });
}

/// The same with op(B) given by where its rows (or, if trans_b, its columns) start: start(i)
/// points at the first float of row i (column i), packed by P::pack_rows / P::pack_columns.
template <class P, class Start>
void gemm_threaded_starts(int nt, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K,
                          float alpha, const float* A, int64_t lda, const Start& start,
                          float beta, const float* bias, float* C, int64_t ldc) {
  if constexpr (P::kDirectB) {
    if (!trans_b && M <= gemm_direct_max_m()) {
      gemm_threaded_split<P>(nt, M, N, [&](int64_t m0, int64_t m1, int64_t n0, int64_t n1) {
        InPlaceB<P, Start> b{start};
        gemm_block_with<P>(trans_a, m0, m1, n0, n1, K, alpha, A, lda, b, beta, bias, C, ldc);
      });
      return;
    }
  }
  const auto pack_b = [&](int64_t kc, int64_t nc, int64_t pc, int64_t jc,
                          typename P::Packed* dst) {
    if (trans_b)
      P::pack_columns(kc, nc, [&](int64_t j) { return start(jc + j) + pc; }, dst);
    else
      P::pack_rows(kc, nc, [&](int64_t k) { return start(pc + k) + jc; }, dst);
  };
  gemm_threaded_packed<P>(nt, trans_a, M, N, K, alpha, A, lda, pack_b, beta, bias, C, ldc);
}

/// op(B) a stored matrix (B, row stride ldb; transposed if trans_b).
template <class P>
void gemm_threaded(int nt, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K,
                   float alpha, const float* A, int64_t lda, const float* B, int64_t ldb,
                   float beta, const float* bias, float* C, int64_t ldc) {
  gemm_threaded_starts<P>(nt, trans_a, trans_b, M, N, K, alpha, A, lda,
                          [=](int64_t i) { return B + i * ldb; }, beta, bias, C, ldc);
}

/// op(B) read through offsets into B (gemm_avx512_rows): row k of op(B) at B + offset[k], or
/// with trans_b column j at B + offset[j].
template <class P>
void gemm_threaded_rows(int nt, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                        const float* A, int64_t lda, const float* B, const int64_t* offset,
                        float beta, float* C, int64_t ldc) {
  gemm_threaded_starts<P>(nt, false, trans_b, M, N, K, alpha, A, lda,
                          [=](int64_t i) { return B + offset[i]; }, beta, nullptr, C, ldc);
}

}  // namespace ipress::kernels::detail

#endif  // __AVX512F__
