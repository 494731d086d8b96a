// Packed-panel SGEMM, AVX-512 (see gemm_avx512.h for the method and the determinism argument).
// Packing reads rows contiguously: an untransposed operand row by row, a transposed one in 16x16
// blocks transposed in registers (instead of AVX-512 gathers: 16 load uops per vector there).
// Block sizes for this machine (per core: L1d 48 KiB, L2 2 MiB): a B micro-panel (kKC x 32
// floats = 32 KiB at kc = 256) stays in L1 while the 14-row A micro-panels of the A block
// (<= kMC x kKC = 336 x 256 floats = 336 KiB) stream from L2; the packed B block (<= 256 x 1024
// floats = 1 MiB) is reused from L2 across the A blocks.
#include "gemm_avx512.h"

#include <omp.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#if defined(__AVX512F__)
#include <immintrin.h>
// GCC 12's unpack/shuffle intrinsics start from _mm512_undefined_ps(), which -Wmaybe-uninitialized
// reports once they are inlined into transpose16 (a known false positive of the headers).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#endif

namespace ipress::kernels::detail {

#if defined(__AVX512F__)
namespace {

constexpr int kMR = 14;         // rows of the micro-tile (one broadcast each per k)
constexpr int kNR = 32;         // columns of the micro-tile (two zmm vectors)
constexpr int64_t kKC = 256;    // max depth of a K block
constexpr int64_t kMC = 336;    // max rows of an A block (24 micro-panels)
constexpr int64_t kNC = 1024;   // max columns of a B block (32 micro-panels)

int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }

// 64-byte aligned per-thread scratch (grows only).
float* scratch(int slot, std::size_t n) {
  thread_local std::vector<float> buffers[2];
  std::vector<float>& b = buffers[slot];
  if (b.size() < n + 16) b.resize(n + 16);
  const auto p = reinterpret_cast<std::uintptr_t>(b.data());
  return reinterpret_cast<float*>((p + 63) & ~static_cast<std::uintptr_t>(63));
}

__mmask16 lanes(int64_t n) {
  return n >= 16 ? static_cast<__mmask16>(0xFFFF)
                 : n <= 0 ? static_cast<__mmask16>(0) : static_cast<__mmask16>((1u << n) - 1u);
}

// out[c] = (src[0 * ld + c], ..., src[15 * ld + c]) for c < 16: a 16x16 block transposed in
// registers (unpack within 128-bit lanes, then 128-bit lane shuffles). Only rows r < nrows and
// columns c < ncols are read; the rest is zero.
inline __attribute__((always_inline)) void transpose16(const float* src, int64_t ld,
                                                      int64_t nrows, int64_t ncols,
                                                      __m512 out[16]) {
  const __mmask16 m = lanes(ncols);
  __m512 r[16], a[16];
#pragma GCC unroll 16
  for (int i = 0; i < 16; ++i)
    r[i] = i < nrows ? _mm512_maskz_loadu_ps(m, src + i * ld) : _mm512_setzero_ps();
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
}

// Packs op(B)(k, j), k < kc, j < nc into panels of kNR columns: panel p holds, for each k,
// the kNR values op(B)(k, p*kNR + 0..31) (zero beyond nc). src points at op(B)(0, 0).
void pack_b(bool trans_b, int64_t kc, int64_t nc, const float* src, int64_t ldb, float* dst) {
  if (!trans_b) {
    // Row k of op(B) is contiguous: read it front to back (prefetcher-friendly), scattering its
    // 32-float pieces to the panels.
    for (int64_t k = 0; k < kc; ++k) {
      const float* s = src + k * ldb;
      float* d = dst + k * kNR;
      for (int64_t j0 = 0; j0 < nc; j0 += kNR, d += kNR * kc) {
        const int64_t w = std::min<int64_t>(kNR, nc - j0);
        _mm512_store_ps(d, _mm512_maskz_loadu_ps(lanes(w), s + j0));
        _mm512_store_ps(d + 16, _mm512_maskz_loadu_ps(lanes(w - 16), s + j0 + 16));
      }
    }
    return;
  }
  // op(B)(k, j) = src[j * ldb + k]: each 16-row half of a panel is read as 16x16 blocks
  // (contiguous along k) and transposed in registers.
  for (int64_t j0 = 0; j0 < nc; j0 += kNR) {
    float* d = dst + j0 * kc;
    for (int64_t half = 0; half < 2; ++half) {
      const int64_t rows = std::min<int64_t>(16, nc - j0 - 16 * half);
      if (rows <= 0) {
        for (int64_t k = 0; k < kc; ++k) _mm512_store_ps(d + k * kNR + 16, _mm512_setzero_ps());
        continue;
      }
      const float* s = src + (j0 + 16 * half) * ldb;
      for (int64_t k0 = 0; k0 < kc; k0 += 16) {
        const int64_t nk = std::min<int64_t>(16, kc - k0);
        __m512 t[16];
        transpose16(s + k0, ldb, rows, nk, t);
        for (int64_t kk = 0; kk < nk; ++kk)
          _mm512_store_ps(d + (k0 + kk) * kNR + 16 * half, t[kk]);
      }
    }
  }
}

// Packs op(A)(i, k), i < mc, k < kc into panels of kMR rows: panel p holds, for each k, the kMR
// values op(A)(p*kMR + 0..13, k) (zero beyond mc). src points at op(A)(0, 0). Stores are
// 16-lane vectors with the top 2 lanes masked off.
void pack_a(bool trans_a, int64_t mc, int64_t kc, const float* src, int64_t lda, float* dst) {
  constexpr __mmask16 kStore = static_cast<__mmask16>((1u << kMR) - 1u);
  for (int64_t i0 = 0; i0 < mc; i0 += kMR) {
    const int64_t h = std::min<int64_t>(kMR, mc - i0);
    const __mmask16 m = lanes(h);
    float* d = dst + i0 * kc;
    if (trans_a) {
      // op(A)(i, k) = src[k * lda + i]: rows of the micro-panel are contiguous.
      const float* s = src + i0;
      for (int64_t k = 0; k < kc; ++k, s += lda, d += kMR)
        _mm512_mask_storeu_ps(d, kStore, _mm512_maskz_loadu_ps(m, s));
    } else {
      // op(A)(i, k) = src[i * lda + k]: 16x16 blocks (rows h..15 zero) transposed in registers.
      const float* s = src + i0 * lda;
      for (int64_t k0 = 0; k0 < kc; k0 += 16) {
        const int64_t nk = std::min<int64_t>(16, kc - k0);
        __m512 t[16];
        transpose16(s + k0, lda, h, nk, t);
        for (int64_t kk = 0; kk < nk; ++kk)
          _mm512_mask_storeu_ps(d + (k0 + kk) * kMR, kStore, t[kk]);
      }
    }
  }
}

// One micro-tile: acc (R x 32) = sum_k a[k*kMR + i] * b[k*kNR + j] in k order, then
// C[i, j] = alpha * acc + beta * C[i, j] for i < R, j < nr (C not read when beta == 0).
template <int R>
void micro_kernel(int64_t kc, const float* __restrict a, const float* __restrict b, float* c,
                  int64_t ldc, int64_t nr, float alpha, float beta) {
  __m512 acc0[R], acc1[R];
#pragma GCC unroll 14
  for (int i = 0; i < R; ++i) {
    acc0[i] = acc1[i] = _mm512_setzero_ps();
    // C's tile is read or written only after the k loop: start fetching it now.
    _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(c + i * ldc + 31), _MM_HINT_T0);
  }
  for (int64_t k = 0; k < kc; ++k, a += kMR, b += kNR) {
    const __m512 b0 = _mm512_load_ps(b), b1 = _mm512_load_ps(b + 16);
#pragma GCC unroll 14
    for (int i = 0; i < R; ++i) {
      const __m512 ai = _mm512_set1_ps(a[i]);
      acc0[i] = _mm512_fmadd_ps(ai, b0, acc0[i]);
      acc1[i] = _mm512_fmadd_ps(ai, b1, acc1[i]);
    }
  }
  const __m512 va = _mm512_set1_ps(alpha), vb = _mm512_set1_ps(beta);
  if (nr == kNR) {
#pragma GCC unroll 14
    for (int i = 0; i < R; ++i) {
      float* ci = c + i * ldc;
      __m512 r0 = _mm512_mul_ps(va, acc0[i]), r1 = _mm512_mul_ps(va, acc1[i]);
      if (beta != 0.0f) {
        r0 = _mm512_fmadd_ps(vb, _mm512_loadu_ps(ci), r0);
        r1 = _mm512_fmadd_ps(vb, _mm512_loadu_ps(ci + 16), r1);
      }
      _mm512_storeu_ps(ci, r0);
      _mm512_storeu_ps(ci + 16, r1);
    }
  } else {
    const __mmask16 m0 = lanes(nr), m1 = lanes(nr - 16);
#pragma GCC unroll 14
    for (int i = 0; i < R; ++i) {
      float* ci = c + i * ldc;
      __m512 r0 = _mm512_mul_ps(va, acc0[i]), r1 = _mm512_mul_ps(va, acc1[i]);
      if (beta != 0.0f) {
        r0 = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m0, ci), r0);
        r1 = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(m1, ci + 16), r1);
      }
      _mm512_mask_storeu_ps(ci, m0, r0);
      _mm512_mask_storeu_ps(ci + 16, m1, r1);
    }
  }
}

using Kernel = void (*)(int64_t, const float*, const float*, float*, int64_t, int64_t, float,
                        float);
constexpr Kernel kKernels[kMR + 1] = {
    nullptr,          micro_kernel<1>,  micro_kernel<2>,  micro_kernel<3>,  micro_kernel<4>,
    micro_kernel<5>,  micro_kernel<6>,  micro_kernel<7>,  micro_kernel<8>,  micro_kernel<9>,
    micro_kernel<10>, micro_kernel<11>, micro_kernel<12>, micro_kernel<13>, micro_kernel<14>};

// The serial product on the sub-block rows [m0, m1) x columns [n0, n1) of C.
void gemm_block(bool trans_a, bool trans_b, int64_t m0, int64_t m1, int64_t n0, int64_t n1,
                int64_t K, float alpha, const float* A, int64_t lda, const float* B, int64_t ldb,
                float beta, float* C, int64_t ldc) {
  // K blocks depend on K only (balanced depth <= kKC): the per-element sum order is fixed.
  const int64_t kc_max = ceil_div(K, ceil_div(K, kKC));
  const int64_t rows = m1 - m0;
  const int64_t mc_max = std::min(
      ceil_div(ceil_div(rows, ceil_div(rows, kMC)), kMR) * kMR, ceil_div(rows, kMR) * kMR);
  const int64_t cols = n1 - n0;
  const int64_t nc_max = ceil_div(ceil_div(cols, ceil_div(cols, kNC)), kNR) * kNR;
  float* bp = scratch(0, static_cast<std::size_t>(kc_max * nc_max));
  float* ap = scratch(1, static_cast<std::size_t>(kc_max * mc_max));
  for (int64_t jc = n0; jc < n1; jc += nc_max) {
    const int64_t nc = std::min(nc_max, n1 - jc);
    for (int64_t pc = 0; pc < K; pc += kc_max) {
      const int64_t kc = std::min(kc_max, K - pc);
      const float beta_k = pc == 0 ? beta : 1.0f;
      pack_b(trans_b, kc, nc, trans_b ? B + jc * ldb + pc : B + pc * ldb + jc, ldb, bp);
      for (int64_t ic = m0; ic < m1; ic += mc_max) {
        const int64_t mc = std::min(mc_max, m1 - ic);
        pack_a(trans_a, mc, kc, trans_a ? A + pc * lda + ic : A + ic * lda + pc, lda, ap);
        for (int64_t jr = 0; jr < nc; jr += kNR) {
          const int64_t nr = std::min<int64_t>(kNR, nc - jr);
          for (int64_t ir = 0; ir < mc; ir += kMR) {
            const int64_t mr = std::min<int64_t>(kMR, mc - ir);
            kKernels[mr](kc, ap + ir * kc, bp + jr * kc, C + (ic + ir) * ldc + jc + jr, ldc, nr,
                         alpha, beta_k);
          }
        }
      }
    }
  }
}

}  // namespace

bool gemm_avx512_covers(int64_t M, int64_t N) { return M >= 2 && N >= 2; }

void gemm_avx512(int nt, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K,
                 float alpha, const float* A, int64_t lda, const float* B, int64_t ldb,
                 float beta, float* C, int64_t ldc) {
  // Split C's larger dimension (edges on whole micro-tiles) into one block per thread.
  const bool split_n = N >= M;
  const int64_t extent = split_n ? N : M, unit = split_n ? kNR : kMR;
  nt = static_cast<int>(std::min<int64_t>(nt, ceil_div(extent, unit)));
  if (nt <= 1) {
    gemm_block(trans_a, trans_b, 0, M, 0, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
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
        gemm_block(trans_a, trans_b, 0, M, e0, e1, K, alpha, A, lda, B, ldb, beta, C, ldc);
      else
        gemm_block(trans_a, trans_b, e0, e1, 0, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
    }
  }
}

#else  // no AVX-512: never called (kHaveGemmAvx512 is false)

bool gemm_avx512_covers(int64_t, int64_t) { return false; }

void gemm_avx512(int, bool, bool, int64_t, int64_t, int64_t, float, const float*, int64_t,
                 const float*, int64_t, float, float*, int64_t) {}

#endif

}  // namespace ipress::kernels::detail
