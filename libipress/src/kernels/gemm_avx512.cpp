// Packed-panel SGEMM, AVX-512 (see gemm_avx512.h for the method and the determinism argument).
// Packing reads rows contiguously: an untransposed operand row by row, a transposed one in 16x16
// blocks transposed in registers (instead of AVX-512 gathers: 16 load uops per vector there).
// Block sizes for this machine (per core: L1d 48 KiB, L2 2 MiB): a B micro-panel (kKC x 32
// floats = 32 KiB at kc = 256) stays in L1 while the 14-row A micro-panels of the A block
// (<= kMC x kKC = 336 x 256 floats = 336 KiB) stream from L2; the packed B block (<= 256 x 1024
// floats = 1 MiB) is reused from L2 across the A blocks.
#include "gemm_avx512.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "gemm_blocking.h"
#include "ipress/base/error.h"

namespace ipress::kernels::detail {

#if defined(__AVX512F__)
namespace {

constexpr int kMR = 14;  // rows of the micro-tile (one broadcast each per k)
constexpr int kNR = 32;  // columns of the micro-tile (two zmm vectors)

struct Fp32Panels {
  using Packed = float;
  static constexpr int kMR = detail::kMR, kNR = detail::kNR;
  static constexpr int64_t kKC = 256;   // max depth of a K block
  static constexpr int64_t kKStep = 1;
  static constexpr int64_t kMC = 336;   // max rows of an A block (24 micro-panels)
  static constexpr int64_t kNC = 1024;  // max columns of a B block (32 micro-panels)
  static constexpr bool kDirectB = true;
  static constexpr bool kInPlaceA = true;
  static int64_t depth(int64_t kc) { return kc; }
  static void pack_a(bool trans_a, int64_t mc, int64_t kc, const float* src, int64_t lda,
                     float* dst);
  template <class RowStart>
  static void pack_rows(int64_t kc, int64_t nc, const RowStart& row, float* dst);
  template <class ColumnStart>
  static void pack_columns(int64_t kc, int64_t nc, const ColumnStart& column, float* dst);
  static void kernel(int mr, int64_t kc, const float* a, const float* b, float* c, int64_t ldc,
                     int64_t nr, float alpha, float beta, const float* bias);
  static void kernel_direct(int mr, int64_t kc, const float* a, const float* const* brow,
                            int64_t col, float* c, int64_t ldc, int64_t nr, float alpha,
                            float beta, const float* bias);
  static void kernel_rows_a(int mr, int64_t kc, const float* a, int64_t lda, const float* b,
                            float* c, int64_t ldc, int64_t nr, float alpha, float beta,
                            const float* bias);
};

// op(B)(k, j), k < kc, j < nc in panels of kNR columns: panel p holds, for each k, the kNR
// values op(B)(k, p*kNR + 0..31) (zero beyond nc).
// Packs kc rows of nc contiguous floats, row k starting at row(k), into kNR-column panels: each
// row read front to back (prefetcher-friendly), its 32-float pieces scattered to the panels.
template <class RowStart>
void Fp32Panels::pack_rows(int64_t kc, int64_t nc, const RowStart& row, float* dst) {
  for (int64_t k = 0; k < kc; ++k) {
    const float* s = row(k);
    float* d = dst + k * kNR;
    for (int64_t j0 = 0; j0 < nc; j0 += kNR, d += kNR * kc) {
      const int64_t w = std::min<int64_t>(kNR, nc - j0);
      _mm512_store_ps(d, _mm512_maskz_loadu_ps(lanes(w), s + j0));
      _mm512_store_ps(d + 16, _mm512_maskz_loadu_ps(lanes(w - 16), s + j0 + 16));
    }
  }
}

// Packs op(B)(k, j) = column(j)[k], k < kc, j < nc (column j's k values contiguous from
// column(j)) into kNR-column panels: each 16-column half of a panel is read as 16x16 blocks and
// transposed in registers.
template <class ColumnStart>
void Fp32Panels::pack_columns(int64_t kc, int64_t nc, const ColumnStart& column, float* dst) {
  for (int64_t j0 = 0; j0 < nc; j0 += kNR) {
    float* d = dst + j0 * kc;
    for (int64_t half = 0; half < 2; ++half) {
      const int64_t rows = std::min<int64_t>(16, nc - j0 - 16 * half);
      if (rows <= 0) {
        for (int64_t k = 0; k < kc; ++k) _mm512_store_ps(d + k * kNR + 16, _mm512_setzero_ps());
        continue;
      }
      const float* s[16];
      for (int64_t i = 0; i < 16; ++i) s[i] = i < rows ? column(j0 + 16 * half + i) : nullptr;
      for (int64_t k0 = 0; k0 < kc; k0 += 16) {
        const int64_t nk = std::min<int64_t>(16, kc - k0);
        const __mmask16 m = lanes(nk);
        __m512 t[16];
#pragma GCC unroll 16
        for (int i = 0; i < 16; ++i)
          t[i] = i < rows ? _mm512_maskz_loadu_ps(m, s[i] + k0) : _mm512_setzero_ps();
        transpose16_regs(t);
        for (int64_t kk = 0; kk < nk; ++kk)
          _mm512_store_ps(d + (k0 + kk) * kNR + 16 * half, t[kk]);
      }
    }
  }
}

// Packs op(A)(i, k), i < mc, k < kc into panels of kMR rows: panel p holds, for each k, the kMR
// values op(A)(p*kMR + 0..13, k) (zero beyond mc). src points at op(A)(0, 0). Stores are
// 16-lane vectors with the top 2 lanes masked off.
void Fp32Panels::pack_a(bool trans_a, int64_t mc, int64_t kc, const float* src, int64_t lda,
                         float* dst) {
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

// One micro-tile: acc (R x 32) = sum_k op(A)(i, k) * op(B)(k, j) in k order, then
// C[i, j] = alpha * acc + beta * C[i, j] for i < R, j < nr (C not read when beta == 0).
// load_b(k) gives op(B)'s 32 values of k (zero past nr); A is a packed panel (k's kMR values at
// a + k * kMR, a_rows == false) or the rows of an untransposed A read in place (row i's k values
// at a + i * lda, a_rows == true; two bases, rows 0-6 and 7-13, keep the addressing in registers).
struct BRow {
  __m512 lo, hi;
};
template <int R, bool a_rows, class LoadB>
inline __attribute__((always_inline)) void tile_product(int64_t kc, const float* __restrict a,
                                                        int64_t lda, const LoadB& load_b,
                                                        float* c, int64_t ldc, int64_t nr,
                                                        float alpha, float beta,
                                                        const float* bias) {
  __m512 acc0[R], acc1[R];
  start_tile<R>(acc0, acc1, c, ldc);
  const float* const a_hi = a_rows ? a + 7 * lda : a;
  for (int64_t k = 0; k < kc; ++k) {
    const BRow b = load_b(k);
    const __m512 b0 = b.lo, b1 = b.hi;
#pragma GCC unroll 14
    for (int i = 0; i < R; ++i) {
      const float v = !a_rows ? a[k * kMR + i] : i < 7 ? a[i * lda + k] : a_hi[(i - 7) * lda + k];
      const __m512 ai = _mm512_set1_ps(v);
      acc0[i] = _mm512_fmadd_ps(ai, b0, acc0[i]);
      acc1[i] = _mm512_fmadd_ps(ai, b1, acc1[i]);
    }
  }
  store_tile<R>(acc0, acc1, c, ldc, nr, alpha, beta, bias);
}

// The packed B panel: k's 32 values at b + k * kNR; A packed or (a_rows) its rows in place.
template <int R, bool a_rows>
void micro_kernel(int64_t kc, const float* __restrict a, int64_t lda, const float* __restrict b,
                  float* c, int64_t ldc, int64_t nr, float alpha, float beta, const float* bias) {
  tile_product<R, a_rows>(
      kc, a, lda,
      [b](int64_t k) {
        return BRow{_mm512_load_ps(b + k * kNR), _mm512_load_ps(b + k * kNR + 16)};
      },
      c, ldc, nr, alpha, beta, bias);
}

using Kernel = void (*)(int64_t, const float*, int64_t, const float*, float*, int64_t, int64_t,
                        float, float, const float*);
template <bool a_rows>
struct Kernels {
  static constexpr Kernel table[kMR + 1] = {
      nullptr,
      micro_kernel<1, a_rows>,  micro_kernel<2, a_rows>,  micro_kernel<3, a_rows>,
      micro_kernel<4, a_rows>,  micro_kernel<5, a_rows>,  micro_kernel<6, a_rows>,
      micro_kernel<7, a_rows>,  micro_kernel<8, a_rows>,  micro_kernel<9, a_rows>,
      micro_kernel<10, a_rows>, micro_kernel<11, a_rows>, micro_kernel<12, a_rows>,
      micro_kernel<13, a_rows>, micro_kernel<14, a_rows>};
};

void Fp32Panels::kernel(int mr, int64_t kc, const float* a, const float* b, float* c, int64_t ldc,
                        int64_t nr, float alpha, float beta, const float* bias) {
  Kernels<false>::table[mr](kc, a, kMR, b, c, ldc, nr, alpha, beta, bias);
}

void Fp32Panels::kernel_rows_a(int mr, int64_t kc, const float* a, int64_t lda, const float* b,
                               float* c, int64_t ldc, int64_t nr, float alpha, float beta,
                               const float* bias) {
  Kernels<true>::table[mr](kc, a, lda, b, c, ldc, nr, alpha, beta, bias);
}

// B read in place: k's 32 values start at brow[k] + col (masked past nr, so the columns beyond
// are zero as in a packed edge panel). The same FMAs in the same order as micro_kernel.
template <int R, bool kFull>
void micro_kernel_direct(int64_t kc, const float* __restrict a, const float* const* brow,
                         int64_t col, float* c, int64_t ldc, int64_t nr, float alpha, float beta,
                         const float* bias) {
  const __mmask16 m0 = lanes(nr), m1 = lanes(nr - 16);
  tile_product<R, false>(
      kc, a, kMR,
      [=](int64_t k) {
        const float* b = brow[k] + col;
        return kFull ? BRow{_mm512_loadu_ps(b), _mm512_loadu_ps(b + 16)}
                     : BRow{_mm512_maskz_loadu_ps(m0, b), _mm512_maskz_loadu_ps(m1, b + 16)};
      },
      c, ldc, nr, alpha, beta, bias);
}

using DirectKernel = void (*)(int64_t, const float*, const float* const*, int64_t, float*,
                              int64_t, int64_t, float, float, const float*);
template <bool kFull>
struct DirectKernels {
  static constexpr DirectKernel table[kMR + 1] = {
      nullptr,
      micro_kernel_direct<1, kFull>,  micro_kernel_direct<2, kFull>,
      micro_kernel_direct<3, kFull>,  micro_kernel_direct<4, kFull>,
      micro_kernel_direct<5, kFull>,  micro_kernel_direct<6, kFull>,
      micro_kernel_direct<7, kFull>,  micro_kernel_direct<8, kFull>,
      micro_kernel_direct<9, kFull>,  micro_kernel_direct<10, kFull>,
      micro_kernel_direct<11, kFull>, micro_kernel_direct<12, kFull>,
      micro_kernel_direct<13, kFull>, micro_kernel_direct<14, kFull>};
};

void Fp32Panels::kernel_direct(int mr, int64_t kc, const float* a, const float* const* brow,
                               int64_t col, float* c, int64_t ldc, int64_t nr, float alpha,
                               float beta, const float* bias) {
  if (nr == kNR) DirectKernels<true>::table[mr](kc, a, brow, col, c, ldc, nr, alpha, beta, bias);
  else DirectKernels<false>::table[mr](kc, a, brow, col, c, ldc, nr, alpha, beta, bias);
}

}  // namespace

int64_t gemm_direct_max_m() {
  static const int64_t bound = [] {
    const char* v = std::getenv("IPRESS_GEMM_DIRECT_MAX_M");
    if (v == nullptr) return int64_t(96);
    char* end = nullptr;
    const long long m = std::strtoll(v, &end, 10);
    if (end == v || *end != '\0' || m < 0)
      throw Error(std::string("IPRESS_GEMM_DIRECT_MAX_M: expected a row count >= 0 ") +
                  "(0: always pack B), got '" + v + "'");
    return static_cast<int64_t>(m);
  }();
  return bound;
}

bool gemm_avx512_covers(int64_t M, int64_t N) { return M >= 2 && N >= 2; }

int64_t gemm_avx512_k_block(int64_t K) { return k_block_depth<Fp32Panels>(K); }

void gemm_avx512(int nt, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K,
                 float alpha, const float* A, int64_t lda, const float* B, int64_t ldb,
                 float beta, const float* bias, float* C, int64_t ldc) {
  gemm_threaded<Fp32Panels>(nt, trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, bias, C,
                            ldc);
}

void gemm_avx512_rows(int nt, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                      const float* A, int64_t lda, const float* B, const int64_t* offset,
                      float beta, float* C, int64_t ldc) {
  gemm_threaded_rows<Fp32Panels>(nt, trans_b, M, N, K, alpha, A, lda, B, offset, beta, C, ldc);
}

#else  // no AVX-512: never called (kHaveGemmAvx512 is false)

int64_t gemm_direct_max_m() { return 0; }

bool gemm_avx512_covers(int64_t, int64_t) { return false; }

int64_t gemm_avx512_k_block(int64_t) { return 0; }

void gemm_avx512(int, bool, bool, int64_t, int64_t, int64_t, float, const float*, int64_t,
                 const float*, int64_t, float, const float*, float*, int64_t) {}

void gemm_avx512_rows(int, bool, int64_t, int64_t, int64_t, float, const float*, int64_t,
                      const float*, const int64_t*, float, float*, int64_t) {}

#endif

}  // namespace ipress::kernels::detail
