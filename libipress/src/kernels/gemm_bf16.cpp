// Packed-panel GEMM with bfloat16 inputs, AVX512_BF16 (see gemm_bf16.h for the layout). Packing
// converts 32 floats at a time to bfloat16 (VCVTNE2PS2BF16) and puts each k pair into one 32-bit
// lane: rows of a transposed-in-memory operand are converted along k and 16x16 blocks of pairs
// transposed in registers; rows along the panel's width are interleaved pairwise (VPERMW). Block
// sizes as the float32 GEMM's in bytes: a B micro-panel of 256 pairs x 32 columns = 32 KiB.
#include "gemm_bf16.h"

#include <algorithm>
#include <cstdint>

#include "gemm_blocking.h"

namespace ipress::kernels::detail {

#if defined(__AVX512F__) && defined(__AVX512BF16__)
namespace {

constexpr int kMR = 14;  // rows of the micro-tile
constexpr int kNR = 32;  // columns of the micro-tile (two zmm vectors)

struct Bf16Panels {
  using Packed = uint32_t;
  static constexpr int kMR = detail::kMR, kNR = detail::kNR;
  static constexpr int64_t kKC = 512;  // max depth of a K block (256 pairs)
  static constexpr int64_t kKStep = 2;
  static constexpr int64_t kMC = 336;
  static constexpr int64_t kNC = 1024;
  static constexpr bool kDirectB = false;  // B must be rounded and paired: always packed
  static constexpr bool kInPlaceA = false;  // and A too
  static int64_t depth(int64_t kc) { return (kc + 1) / 2; }
  static void pack_a(bool trans_a, int64_t mc, int64_t kc, const float* src, int64_t lda,
                     uint32_t* dst);
  template <class RowStart>
  static void pack_rows(int64_t kc, int64_t nc, const RowStart& row, uint32_t* dst);
  template <class ColumnStart>
  static void pack_columns(int64_t kc, int64_t nc, const ColumnStart& column, uint32_t* dst);
  static void kernel(int mr, int64_t kp, const uint32_t* a, const uint32_t* b, float* c,
                     int64_t ldc, int64_t nr, float alpha, float beta, const float* bias);
};

// 32 floats (lo = elements 0-15, hi = 16-31) rounded to bfloat16, in order, as 16 32-bit lanes.
inline __m512i to_bf16(__m512 lo, __m512 hi) {
  return reinterpret_cast<__m512i>(_mm512_cvtne2ps_pbh(hi, lo));
}

// Lane i = (bf16(even[i]), bf16(odd[i])): two 16-float rows interleaved as pairs.
inline __m512i interleave_bf16(__m512 even, __m512 odd) {
  // After to_bf16 the 16-bit elements are even[0..15], odd[0..15]; pick them alternately.
  alignas(64) static constexpr uint16_t kIdx[32] = {0, 16, 1, 17, 2,  18, 3,  19, 4,  20, 5,
                                                    21, 6, 22, 7, 23, 8, 24, 9,  25, 10, 26,
                                                    11, 27, 12, 28, 13, 29, 14, 30, 15, 31};
  return _mm512_permutexvar_epi16(_mm512_load_si512(kIdx), to_bf16(even, odd));
}

// Rows r < nrows (row r's first k value at row(r)), k values [0, nk) with nk <= 32, as 16 pairs
// per row, transposed: out[q] lane r = pair q of row r (zero past nrows or nk).
template <class Row>
inline __attribute__((always_inline)) void pairs_transposed(const Row& row, int64_t nrows,
                                                           int64_t nk, __m512 out[16]) {
  const __mmask16 m0 = lanes(nk), m1 = lanes(nk - 16);
#pragma GCC unroll 16
  for (int r = 0; r < 16; ++r) {
    if (r < nrows) {
      const float* s = row(r);
      out[r] = _mm512_castsi512_ps(
          to_bf16(_mm512_maskz_loadu_ps(m0, s), _mm512_maskz_loadu_ps(m1, s + 16)));
    } else {
      out[r] = _mm512_setzero_ps();
    }
  }
  transpose16_regs(out);
}

// Packs kc rows of nc floats, row k starting at row(k), into kNR-column panels of ceil(kc / 2)
// pairs: rows 2p and 2p + 1 interleaved (the odd last row paired with zeros).
template <class RowStart>
void Bf16Panels::pack_rows(int64_t kc, int64_t nc, const RowStart& row, uint32_t* dst) {
  const int64_t kp = (kc + 1) / 2;
  for (int64_t p = 0; p < kp; ++p) {
    const float* s0 = row(2 * p);
    const float* s1 = 2 * p + 1 < kc ? row(2 * p + 1) : nullptr;
    uint32_t* d = dst + p * kNR;
    for (int64_t j0 = 0; j0 < nc; j0 += kNR, d += kNR * kp) {
      for (int h = 0; h < 2; ++h) {
        const __mmask16 m = lanes(nc - j0 - 16 * h);
        const __m512 e = _mm512_maskz_loadu_ps(m, s0 + j0 + 16 * h);
        const __m512 o = s1 ? _mm512_maskz_loadu_ps(m, s1 + j0 + 16 * h) : _mm512_setzero_ps();
        _mm512_store_si512(d + 16 * h, interleave_bf16(e, o));
      }
    }
  }
}

// Packs op(B)(k, j) = column(j)[k], k < kc, j < nc (column j's k values contiguous from
// column(j)) into kNR-column panels of pairs: blocks of 16 columns x 16 pairs transposed in
// registers.
template <class ColumnStart>
void Bf16Panels::pack_columns(int64_t kc, int64_t nc, const ColumnStart& column, uint32_t* dst) {
  const int64_t kp = (kc + 1) / 2;
  for (int64_t j0 = 0; j0 < nc; j0 += kNR) {
    uint32_t* d = dst + j0 * kp;
    for (int h = 0; h < 2; ++h) {
      const int64_t rows = std::min<int64_t>(16, nc - j0 - 16 * h);
      if (rows <= 0) {
        for (int64_t p = 0; p < kp; ++p)
          _mm512_store_si512(d + p * kNR + 16, _mm512_setzero_si512());
        continue;
      }
      const float* s[16];
      for (int64_t i = 0; i < 16; ++i) s[i] = i < rows ? column(j0 + 16 * h + i) : nullptr;
      for (int64_t k0 = 0; k0 < kc; k0 += 32) {
        const int64_t nk = std::min<int64_t>(32, kc - k0), np = (nk + 1) / 2;
        __m512 t[16];
        pairs_transposed([&](int r) { return s[r] + k0; }, rows, nk, t);
        for (int64_t q = 0; q < np; ++q)
          _mm512_store_si512(d + (k0 / 2 + q) * kNR + 16 * h, _mm512_castps_si512(t[q]));
      }
    }
  }
}

// op(A)(i, k), i < mc, k < kc into kMR-row panels of ceil(kc / 2) pairs (14 of 16 lanes stored).
void Bf16Panels::pack_a(bool trans_a, int64_t mc, int64_t kc, const float* src, int64_t lda,
                         uint32_t* dst) {
  constexpr __mmask16 kStore = static_cast<__mmask16>((1u << kMR) - 1u);
  const int64_t kp = (kc + 1) / 2;
  for (int64_t i0 = 0; i0 < mc; i0 += kMR) {
    const int64_t h = std::min<int64_t>(kMR, mc - i0);
    uint32_t* d = dst + i0 * kp;
    if (trans_a) {
      // op(A)(i, k) = src[k * lda + i]: rows k and k+1 are contiguous along i.
      const __mmask16 m = lanes(h);
      for (int64_t p = 0; p < kp; ++p) {
        const float* s = src + 2 * p * lda + i0;
        const __m512 e = _mm512_maskz_loadu_ps(m, s);
        const __m512 o = 2 * p + 1 < kc ? _mm512_maskz_loadu_ps(m, s + lda) : _mm512_setzero_ps();
        _mm512_mask_storeu_epi32(d + p * kMR, kStore, interleave_bf16(e, o));
      }
    } else {
      // op(A)(i, k) = src[i * lda + k]: row i's k values are contiguous.
      const float* s = src + i0 * lda;
      for (int64_t k0 = 0; k0 < kc; k0 += 32) {
        const int64_t nk = std::min<int64_t>(32, kc - k0), np = (nk + 1) / 2;
        __m512 t[16];
        pairs_transposed([&](int r) { return s + k0 + r * lda; }, h, nk, t);
        for (int64_t q = 0; q < np; ++q)
          _mm512_mask_storeu_epi32(d + (k0 / 2 + q) * kMR, kStore, _mm512_castps_si512(t[q]));
      }
    }
  }
}

// acc (R x 32) = sum over pairs p of a-pair(i, p) . b-pair(p, j), in p order; then the epilogue.
template <int R>
void micro_kernel(int64_t kp, const uint32_t* __restrict a, const uint32_t* __restrict b,
                  float* c, int64_t ldc, int64_t nr, float alpha, float beta,
                  const float* bias) {
  __m512 acc0[R], acc1[R];
  start_tile<R>(acc0, acc1, c, ldc);
  for (int64_t p = 0; p < kp; ++p, a += kMR, b += kNR) {
    const __m512bh b0 = reinterpret_cast<__m512bh>(_mm512_load_si512(b));
    const __m512bh b1 = reinterpret_cast<__m512bh>(_mm512_load_si512(b + 16));
#pragma GCC unroll 14
    for (int i = 0; i < R; ++i) {
      const __m512bh ai = reinterpret_cast<__m512bh>(_mm512_set1_epi32(static_cast<int>(a[i])));
      acc0[i] = _mm512_dpbf16_ps(acc0[i], ai, b0);
      acc1[i] = _mm512_dpbf16_ps(acc1[i], ai, b1);
    }
  }
  store_tile<R>(acc0, acc1, c, ldc, nr, alpha, beta, bias);
}

using Kernel = void (*)(int64_t, const uint32_t*, const uint32_t*, float*, int64_t, int64_t,
                        float, float, const float*);
constexpr Kernel kKernels[kMR + 1] = {
    nullptr,          micro_kernel<1>,  micro_kernel<2>,  micro_kernel<3>,  micro_kernel<4>,
    micro_kernel<5>,  micro_kernel<6>,  micro_kernel<7>,  micro_kernel<8>,  micro_kernel<9>,
    micro_kernel<10>, micro_kernel<11>, micro_kernel<12>, micro_kernel<13>, micro_kernel<14>};

void Bf16Panels::kernel(int mr, int64_t kp, const uint32_t* a, const uint32_t* b, float* c,
                        int64_t ldc, int64_t nr, float alpha, float beta, const float* bias) {
  kKernels[mr](kp, a, b, c, ldc, nr, alpha, beta, bias);
}

}  // namespace

void gemm_bf16(int nt, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
               const float* A, int64_t lda, const float* B, int64_t ldb, float beta,
               const float* bias, float* C, int64_t ldc) {
  gemm_threaded<Bf16Panels>(nt, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, bias, C,
                            ldc);
}

void gemm_bf16_rows(int nt, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                    const float* A, int64_t lda, const float* B, const int64_t* offset,
                    float beta, float* C, int64_t ldc) {
  gemm_threaded_rows<Bf16Panels>(nt, trans_b, M, N, K, alpha, A, lda, B, offset, beta, C, ldc);
}

#else  // no AVX512_BF16: never called (kHaveGemmBf16 is false)

void gemm_bf16(int, bool, bool, int64_t, int64_t, int64_t, float, const float*, int64_t,
               const float*, int64_t, float, const float*, float*, int64_t) {}

void gemm_bf16_rows(int, bool, int64_t, int64_t, int64_t, float, const float*, int64_t,
                    const float*, const int64_t*, float, float*, int64_t) {}

#endif

}  // namespace ipress::kernels::detail
