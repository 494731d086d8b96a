// Winograd F(4x4, 3x3) (winograd.h). The transforms, for a 6x6 input tile d, a 3x3 filter g and
// the 6x6 product m of their transforms (interpolation points 0, 1, -1, 2, -2 and infinity):
//   B^T = [4  0 -5  0 1 0;  0 -4 -4  1 1 0;  0  4 -4 -1 1 0;
//          0 -2 -1  2 1 0;  0  2 -1 -2 1 0;  0  4  0 -5 0 1]      V = B^T d B
//   G   = [1/4 0 0; -1/6 -1/6 -1/6; -1/6 1/6 -1/6;
//          1/24 1/12 1/6; 1/24 -1/12 1/6; 0 0 1]                  U = G g G^T
//   A^T = [1 1 1 1 1 0; 0 1 -1 2 -2 0; 0 1 1 4 4 0; 0 1 -1 8 -8 1] Y = A^T m A (the 4x4 output tile)
// (Lavin & Gray 2016.) 36 multiplications per 4x4 output tile and channel pair instead of 144.
// B^T and A^T are exact in float32; G is not, so the filter transforms (and the weight gradient's
// G^T dU G) are computed in double and rounded once.
//
// Layout as F(2x2)'s (winograd.cpp): blocks of whole tile rows, each tile row tw = ceil(ow / 4)
// tiles and one junk column wide; per block V[xi][c][column] for the 36 tile positions, the 36
// products M[xi] (k, columns) = U[xi] (k, c) x V[xi] (c, columns), then Y. The input rows are split
// into their four column phases first (phase r holds padded[4 q + r]), so that tile tx reads
// contiguous values (p0..p3[tx], p0[tx + 1], p1[tx + 1]) and the loops over tiles vectorise. The
// forward's bits do not depend on the blocks or the thread count; the weight gradient's sums over
// the blocks do (fixed by the shape and the thread count).
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <vector>

#include "ipress/base/error.h"
#include "winograd.h"

#if defined(__AVX512F__)
#include <immintrin.h>
// GCC 12's unpack/shuffle intrinsics start from _mm512_undefined_ps(), which -Wmaybe-uninitialized
// reports once they are inlined (a known false positive of the headers; gemm_blocking.h too).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif

#include "gemm_blocking.h"
#include "parallel.h"
#include "winograd_driver.h"
#include "workspace.h"

namespace ipress::kernels::detail {
namespace {

constexpr int64_t kTile = 4;                      // output tile
constexpr int kPositions = 36;                    // (kTile + 2)^2 tile positions xi
// Below this many tile columns in all, F(2x2) (or the products) run: with few tiles the 36 products
// per block are narrow and the filters' transforms (36 k c floats) are amortised over few columns
// (bm_conv: ResNet-18's layer3 at batch 8, 192 columns, 9.7 ms against F(2x2)'s 8.4 ms; the quick
// encoder's conv3 at batch 1, 28 columns, 0.18 against 0.13 ms). It also covers the weight gradient.
constexpr int64_t kMinColumns = 512;
constexpr double kMaxMultiplicationRatio = 0.6;

using Blocks = WinogradBlocks;

// The 1-D transforms (B^T, A^T, A and G^T applied to one line of values). T is float, a vector of
// floats (__m512) or of doubles (__m512d): each lane is transformed the same way.
template <class T>
inline void input_1d(const T x[6], T y[6]) {  // y = B^T x
  const T a = x[4] - x[2], b = x[3] - x[1];
  y[0] = 4.0f * x[0] - 5.0f * x[2] + x[4];
  y[1] = (x[3] + x[4]) - 4.0f * (x[1] + x[2]);
  y[2] = (x[4] - x[3]) + 4.0f * (x[1] - x[2]);
  y[3] = a + 2.0f * b;
  y[4] = a - 2.0f * b;
  y[5] = 4.0f * x[1] - 5.0f * x[3] + x[5];
}

template <class T>
inline void output_1d(const T m[6], T y[4]) {  // y = A^T m
  const T sp = m[1] + m[2], sm = m[1] - m[2], tp = m[3] + m[4], tm = m[3] - m[4];
  y[0] = m[0] + sp + tp;
  y[1] = sm + 2.0f * tm;
  y[2] = sp + 4.0f * tp;
  y[3] = sm + 8.0f * tm + m[5];
}

template <class T>
inline void output_grad_1d(const T y[4], T p[6]) {  // p = A y (A^T's transpose)
  const T e = y[0] + y[2], o = y[1] + y[3], e4 = y[0] + 4.0f * y[2], o8 = 2.0f * y[1] + 8.0f * y[3];
  p[0] = y[0];
  p[1] = e + o;
  p[2] = e - o;
  p[3] = e4 + o8;
  p[4] = e4 - o8;
  p[5] = y[3];
}

constexpr double kSixth = 1.0 / 6.0, kTwelfth = 1.0 / 12.0, kTwentyFourth = 1.0 / 24.0;

template <class T>
inline void filter_1d(const T g[3], T u[6]) {  // u = G g
  u[0] = 0.25 * g[0];
  u[1] = -kSixth * (g[0] + g[1] + g[2]);
  u[2] = -kSixth * (g[0] - g[1] + g[2]);
  u[3] = kTwentyFourth * g[0] + kTwelfth * g[1] + kSixth * g[2];
  u[4] = kTwentyFourth * g[0] - kTwelfth * g[1] + kSixth * g[2];
  u[5] = g[2];
}

template <class T>
inline void filter_grad_1d(const T u[6], T g[3]) {  // g = G^T u
  g[0] = 0.25 * u[0] - kSixth * (u[1] + u[2]) + kTwentyFourth * (u[3] + u[4]);
  g[1] = kSixth * (u[2] - u[1]) + kTwelfth * (u[3] - u[4]);
  g[2] = kSixth * ((u[3] + u[4]) - (u[1] + u[2])) + u[5];
}

inline __mmask8 lanes8(int64_t n) { return static_cast<__mmask8>(n >= 8 ? 0xFFu : (1u << n) - 1u); }

// U[xi][ko][ci] = (G g G^T)[xi] for the filter g of (ko, ci), in double, rounded once; 8 input
// channels at a time.
void transform_weights(const WinogradShape& s, const float* weight, float* u, int nt) {
  const int64_t kc = s.k * s.c;
  parallel_for(nt, s.k, [&](int64_t ko) {
    for (int64_t c0 = 0; c0 < s.c; c0 += 8) {
      const int64_t nl = std::min<int64_t>(8, s.c - c0);
      alignas(64) double g[9][8] = {};
      for (int64_t l = 0; l < nl; ++l)
        for (int tap = 0; tap < 9; ++tap) g[tap][l] = weight[(ko * s.c + c0 + l) * 9 + tap];
      __m512d t[6][3];  // t = G g: column j of g through G
      for (int j = 0; j < 3; ++j) {
        const __m512d col[3] = {_mm512_load_pd(g[j]), _mm512_load_pd(g[3 + j]), _mm512_load_pd(g[6 + j])};
        __m512d out[6];
        filter_1d(col, out);
        for (int r = 0; r < 6; ++r) t[r][j] = out[r];
      }
      const __mmask8 m = lanes8(nl);
      for (int r = 0; r < 6; ++r) {
        __m512d out[6];
        filter_1d(t[r], out);
        for (int q = 0; q < 6; ++q)
          _mm256_mask_storeu_ps(u + (r * 6 + q) * kc + ko * s.c + c0, m, _mm512_cvtpd_ps(out[q]));
      }
    }
  });
}

// Rows of w values with pad_w zeros before them (and zeros after), split into their four column
// phases: p[r][q] = padded[4 q + r] for q < span, where padded[j] = row[j - pad_w]. Exact copies,
// from masked loads (which read nothing outside the row) and permutes. The loads' masks and
// offsets depend on the row's shape alone, so they are worked out once for all the rows of a
// convolution (the quick encoder's rows are 22 wide: one step of 16 phase values per row).
class RowSplitter {
 public:
  RowSplitter(int64_t w, int64_t pad_w, int64_t span)
      : span_(span), heap_((span + 15) / 16 > kInline ? static_cast<std::size_t>((span + 15) / 16) : 0) {
    steps_ = heap_.empty() ? inline_ : heap_.data();  // (which is why it is not copyable)
    for (int r = 0; r < 4; ++r)  // lanes 0-7: values r, r + 4, ..., r + 28 of a 32-value pair
      idx_[r] = _mm512_setr_epi32(r, r + 4, r + 8, r + 12, r + 16, r + 20, r + 24, r + 28, r, r + 4, r + 8, r + 12,
                                  r + 16, r + 20, r + 24, r + 28);
    for (int64_t q0 = 0; q0 < span; q0 += 16) {
      Step& st = steps_[count_++];
      for (int k = 0; k < 4; ++k) {
        // padded[4 q0 + 16 k + l] for l < 16 is row[first + l] where that lies inside the row
        st.first[k] = 4 * q0 + 16 * k - pad_w;
        st.load[k] = winograd::row_window_mask(st.first[k], w);
      }
      st.store = lanes(span - q0);
    }
  }

  RowSplitter(const RowSplitter&) = delete;
  RowSplitter& operator=(const RowSplitter&) = delete;

  void split(const float* row, float* const p[4]) const {
    for (int64_t si = 0; si < count_; ++si) {
      const Step& st = steps_[si];
      const int64_t q0 = 16 * si;
      __m512 v[4];
      for (int k = 0; k < 4; ++k) v[k] = winograd::load_row_window(row, st.first[k], st.load[k]);
      for (int r = 0; r < 4; ++r) {
        const __m512 lo = _mm512_permutex2var_ps(v[0], idx_[r], v[1]), hi = _mm512_permutex2var_ps(v[2], idx_[r], v[3]);
        _mm512_mask_storeu_ps(p[r] + q0, st.store, _mm512_shuffle_f32x4(lo, hi, 0x44));
      }
    }
  }

  void zero(float* const p[4]) const {
    for (int r = 0; r < 4; ++r) std::fill(p[r], p[r] + span_, 0.0f);
  }

 private:
  struct Step {
    __mmask16 load[4];
    int64_t first[4];
    __mmask16 store;
  };
  // The steps of rows up to 8 x 16 phase values (512 wide) are kept in place: a splitter is made
  // for every channel of every block, and most rows are far narrower.
  static constexpr int64_t kInline = 8;
  int64_t span_;
  __m512i idx_[4];
  Step inline_[kInline];
  std::vector<Step> heap_;  // all the steps of wider rows
  Step* steps_ = nullptr;
  int64_t count_ = 0;
};

// V of channel ci for the block's tile rows [r0, r1) into v (xi stride xs). Column (r - r0) *
// span + tx holds tile tx of tile row r; the last column of each tile row (tx = tw) is junk that
// the products carry along and the output transform skips. ph: scratch of 24 * (cols + 1) floats
// (the six input rows' four phases). 16 tiles at a time, the last 16 masked, so every tile takes
// the same instructions.
void transform_input_block(const WinogradShape& s, const Blocks& b, const float* x, int64_t ci, int64_t r0,
                           int64_t r1, float* ph, float* v, int64_t xs) {
  const int64_t span = b.tw + 1, cols = (r1 - r0) * span;
  float* p[6][4];
  for (int i = 0; i < 6; ++i)
    for (int r = 0; r < 4; ++r) {
      p[i][r] = ph + (i * 4 + r) * (cols + 1);
      p[i][r][cols] = 0.0f;
    }
  const RowSplitter splitter(s.w, s.pad_w, span);
  for (int64_t row = r0; row < r1; ++row) {
    const int64_t n = row / b.th, ty = row % b.th, at = (row - r0) * span;
    for (int i = 0; i < 6; ++i) {
      float* const dst[4] = {p[i][0] + at, p[i][1] + at, p[i][2] + at, p[i][3] + at};
      const int64_t iy = kTile * ty - s.pad_h + i;
      if (iy < 0 || iy >= s.h)
        splitter.zero(dst);
      else
        splitter.split(x + ((n * s.c + ci) * s.h + iy) * s.w, dst);
    }
  }
  for (int64_t j0 = 0; j0 < cols; j0 += 16) {
    const __mmask16 m = lanes(cols - j0);
    __m512 t[6][6];  // t = B^T d: column q of the tiles through B^T
    for (int q = 0; q < 6; ++q) {
      const int r = q & 3;
      const int64_t at = j0 + (q >> 2);  // columns 4 and 5 are the next tile's phases 0 and 1
      __m512 col[6];
      for (int i = 0; i < 6; ++i) col[i] = _mm512_maskz_loadu_ps(m, p[i][r] + at);
      __m512 out[6];
      input_1d(col, out);
      for (int i = 0; i < 6; ++i) t[i][q] = out[i];
    }
    for (int i = 0; i < 6; ++i) {
      __m512 out[6];
      input_1d(t[i], out);
      for (int q = 0; q < 6; ++q) _mm512_mask_storeu_ps(v + (i * 6 + q) * xs + j0, m, out[q]);
    }
  }
}

// Four vectors of 16 values (a[0..3][l]) interleaved to 64 consecutive values a[0][0], a[1][0],
// a[2][0], a[3][0], a[0][1], ...
inline void store_interleaved4(const __m512 a[4], float* out) {
  const __m512 t0 = _mm512_unpacklo_ps(a[0], a[1]), t1 = _mm512_unpackhi_ps(a[0], a[1]);
  const __m512 t2 = _mm512_unpacklo_ps(a[2], a[3]), t3 = _mm512_unpackhi_ps(a[2], a[3]);
  // u[k]'s 128-bit lane L holds value 4 L + k of each input
  const __m512 u0 = _mm512_shuffle_ps(t0, t2, 0x44), u1 = _mm512_shuffle_ps(t0, t2, 0xEE);
  const __m512 u2 = _mm512_shuffle_ps(t1, t3, 0x44), u3 = _mm512_shuffle_ps(t1, t3, 0xEE);
  const __m512 v0 = _mm512_shuffle_f32x4(u0, u1, 0x44), v1 = _mm512_shuffle_f32x4(u2, u3, 0x44);
  const __m512 v2 = _mm512_shuffle_f32x4(u0, u1, 0xEE), v3 = _mm512_shuffle_f32x4(u2, u3, 0xEE);
  _mm512_storeu_ps(out, _mm512_shuffle_f32x4(v0, v1, 0x88));
  _mm512_storeu_ps(out + 16, _mm512_shuffle_f32x4(v0, v1, 0xDD));
  _mm512_storeu_ps(out + 32, _mm512_shuffle_f32x4(v2, v3, 0x88));
  _mm512_storeu_ps(out + 48, _mm512_shuffle_f32x4(v2, v3, 0xDD));
}

// Row stride of transform_output_row's scratch: 4 values for each of tw tiles rounded up to 16.
int64_t output_row_stride(int64_t tw) { return kTile * ((tw + 15) / 16 * 16); }

// Y = A^T m A (+ bias) of one tile row of output channel ko from m (xi stride xs), written to y.
// rows: scratch of 4 * output_row_stride(tw) floats.
void transform_output_row(const WinogradShape& s, const float* m, int64_t xs, float bias, int64_t n,
                          int64_t ko, int64_t ty, int64_t tw, float* rows, float* y) {
  const int64_t rs = output_row_stride(tw);
  const __m512 vb = _mm512_set1_ps(bias);
  for (int64_t tx0 = 0; tx0 < tw; tx0 += 16) {
    const __mmask16 mk = lanes(tw - tx0);
    __m512 q[4][6];  // q = A^T m: column c of the tiles' m through A^T
    for (int c = 0; c < 6; ++c) {
      __m512 col[6];
      for (int r = 0; r < 6; ++r) col[r] = _mm512_maskz_loadu_ps(mk, m + (r * 6 + c) * xs + tx0);
      __m512 out[4];
      output_1d(col, out);
      for (int i = 0; i < 4; ++i) q[i][c] = out[i];
    }
    for (int i = 0; i < 4; ++i) {
      __m512 out[4];
      output_1d(q[i], out);
      for (int jx = 0; jx < 4; ++jx) out[jx] = _mm512_add_ps(out[jx], vb);
      store_interleaved4(out, rows + i * rs + kTile * tx0);
    }
  }
  const int64_t oh = s.out_h(), ow = s.out_w();
  float* plane = y + (n * s.k + ko) * oh * ow;
  for (int64_t i = 0; i < kTile && kTile * ty + i < oh; ++i)
    std::memcpy(plane + (kTile * ty + i) * ow, rows + i * rs, sizeof(float) * ow);
}

// dM = A dY A^T of the block's tile rows [r0, r1) of output channel ko into dm (xi stride xs),
// in V's columns: outputs past the edges and the junk columns are zero, so they add nothing. The
// four output rows of a tile row are split into their column phases (RowSplitter, zero past ow),
// so tile tx's dY row i is (e[i][0..3][tx]). ph: scratch of 16 * (tw + 1) floats.
void transform_output_grad_block(const WinogradShape& s, const Blocks& b, const float* dy, int64_t ko, int64_t r0,
                                 int64_t r1, float* ph, float* dm, int64_t xs) {
  const int64_t oh = s.out_h(), ow = s.out_w(), span = b.tw + 1;
  float* e[4][4];
  for (int i = 0; i < 4; ++i)
    for (int r = 0; r < 4; ++r) e[i][r] = ph + (i * 4 + r) * span;
  const RowSplitter splitter(ow, 0, span);
  for (int64_t row = r0; row < r1; ++row) {
    const int64_t n = row / b.th, ty = row % b.th, at = (row - r0) * span;
    const float* plane = dy + (n * s.k + ko) * oh * ow;
    for (int i = 0; i < 4; ++i) {
      if (kTile * ty + i < oh)
        splitter.split(plane + (kTile * ty + i) * ow, e[i]);
      else
        splitter.zero(e[i]);
    }
    float* out = dm + at;
    for (int64_t tx0 = 0; tx0 < span; tx0 += 16) {
      const __mmask16 mk = lanes(span - tx0);
      __m512 t[6][4];  // t = A dY: column c of the tiles' dY through A
      for (int c = 0; c < 4; ++c) {
        __m512 col[4];
        for (int i = 0; i < 4; ++i) col[i] = _mm512_maskz_loadu_ps(mk, e[i][c] + tx0);
        __m512 o[6];
        output_grad_1d(col, o);
        for (int i = 0; i < 6; ++i) t[i][c] = o[i];
      }
      for (int i = 0; i < 6; ++i) {
        __m512 o[6];
        output_grad_1d(t[i], o);
        for (int q = 0; q < 6; ++q) _mm512_mask_storeu_ps(out + (i * 6 + q) * xs + tx0, mk, o[q]);
      }
    }
  }
}

// dweight[ko][ci] = G^T dU G for the 36 sums dU[xi][ko][ci], in double, rounded once; 8 input
// channels at a time.
void weight_grad_from_sums(const WinogradShape& s, const float* du, float* dweight, int nt) {
  const int64_t kc = s.k * s.c;
  parallel_for(nt, s.k, [&](int64_t ko) {
    for (int64_t c0 = 0; c0 < s.c; c0 += 8) {
      const int64_t nl = std::min<int64_t>(8, s.c - c0);
      const __mmask8 m = lanes8(nl);
      __m512d t[3][6];  // t = G^T dU: column q of dU through G^T
      for (int q = 0; q < 6; ++q) {
        __m512d col[6];
        for (int r = 0; r < 6; ++r)
          col[r] = _mm512_cvtps_pd(_mm256_maskz_loadu_ps(m, du + (r * 6 + q) * kc + ko * s.c + c0));
        __m512d out[3];
        filter_grad_1d(col, out);
        for (int i = 0; i < 3; ++i) t[i][q] = out[i];
      }
      alignas(64) float g[9][8];
      for (int i = 0; i < 3; ++i) {
        __m512d out[3];
        filter_grad_1d(t[i], out);
        for (int j = 0; j < 3; ++j) _mm256_store_ps(g[i * 3 + j], _mm512_cvtpd_ps(out[j]));
      }
      for (int64_t l = 0; l < nl; ++l)
        for (int tap = 0; tap < 9; ++tap) dweight[(ko * s.c + c0 + l) * 9 + tap] = g[tap][l];
    }
  });
}

// The form for winograd_driver.h.
struct F4x4 {
  static constexpr int64_t kTile = detail::kTile;
  static constexpr int kPositions = detail::kPositions;
  static int64_t input_scratch(int64_t cols) { return 24 * (cols + 1); }
  static int64_t output_scratch(int64_t tw) { return kTile * output_row_stride(tw); }
  static constexpr auto transform_weights = &detail::transform_weights;
  static constexpr auto transform_input_block = &detail::transform_input_block;
  static constexpr auto transform_output_row = &detail::transform_output_row;
  static constexpr auto transform_output_grad_block = &detail::transform_output_grad_block;
  static constexpr auto weight_grad_from_sums = &detail::weight_grad_from_sums;
};

}  // namespace

bool winograd_4x4_fits(const WinogradShape& s) {
  const int64_t th = (s.out_h() + kTile - 1) / kTile, tw = (s.out_w() + kTile - 1) / kTile;
  return s.n * th * (tw + 1) >= kMinColumns && winograd_tiles_pay(s, kTile, kMaxMultiplicationRatio);
}

void conv3x3_winograd_4x4(const WinogradShape& s, const float* x, const float* weight, const float* bias,
                          float* y) {
  winograd::forward<F4x4>(s, x, weight, bias, y);
}

void conv3x3_winograd_4x4_weight_grad(const WinogradShape& s, const float* x, const float* dy, float* dweight) {
  winograd::weight_grad<F4x4>(s, x, dy, dweight);
}

}  // namespace ipress::kernels::detail

#else  // without AVX-512 the F(2x2) transforms or the GEMM products run (winograd_4x4_fits is false)

namespace ipress::kernels::detail {

bool winograd_4x4_fits(const WinogradShape&) { return false; }
void conv3x3_winograd_4x4(const WinogradShape&, const float*, const float*, const float*, float*) {
  throw Error("Winograd F(4x4, 3x3) needs an AVX-512 build (winograd_4x4_fits is false here)");
}
void conv3x3_winograd_4x4_weight_grad(const WinogradShape&, const float*, const float*, float*) {
  throw Error("Winograd F(4x4, 3x3) needs an AVX-512 build (winograd_4x4_fits is false here)");
}

}  // namespace ipress::kernels::detail

#endif
