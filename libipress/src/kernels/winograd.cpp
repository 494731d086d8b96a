// Winograd F(2x2, 3x3) (winograd.h). The transforms, for a 4x4 input tile d, a 3x3 filter g and
// the 4x4 product m of their transforms:
//   B^T = [1 0 -1 0; 0 1 1 0; 0 -1 1 0; 0 1 0 -1]     V = B^T d B
//   G   = [1 0 0; 1/2 1/2 1/2; 1/2 -1/2 1/2; 0 0 1]    U = G g G^T
//   A^T = [1 1 1 0; 0 1 -1 -1]                         Y = A^T m A (the 2x2 output tile)
// (Lavin & Gray 2016, "Fast Algorithms for Convolutional Neural Networks".) Every coefficient is
// exact in float32.
//
// Layout: the output tiles are taken by tile rows ((image, tile row) pairs, each tw = ceil(ow / 2)
// tiles wide, plus one junk column so that one loop runs over a whole block), a block of whole
// tile rows at a time, sized so that its transformed inputs and products (16 x (c + k) floats per
// column) stay in L2. Per block: V[xi][c][column] for the 16 tile positions xi, the 16 products
// M[xi] (k, columns) = U[xi] (k, c) x V[xi] (c, columns), then Y. The input rows are split into
// even and odd columns first, so that tile tx reads contiguous values (even[tx], odd[tx],
// even[tx + 1], odd[tx + 1]) and the loops over tiles vectorise. A product's column depends on
// its own column of V alone, so the forward's bits do not depend on the blocks; the weight
// gradient's sums over the blocks do (fixed by the shape and the thread count).
#include "winograd.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "parallel.h"
#include "winograd_driver.h"
#include "workspace.h"

namespace ipress::kernels::detail {
namespace {

// Below this many tile columns in all the weight gradient's transforms cost more than its products
// save (bm_conv: the quick encoder's conv3 at batch 1, 96 columns, 0.50 ms against 0.31).
constexpr int64_t kMinWeightGradColumns = 512;
constexpr double kMaxMultiplicationRatio = 0.6;  // winograd_fits

using Blocks = WinogradBlocks;

// U[xi][ko][ci] = (G g G^T)[xi] for the filter g of (ko, ci), 16 input channels at a time (their
// taps transposed first, so that each step is one vector operation and each plane gets one store).
void transform_weights(const WinogradShape& s, const float* weight, float* u, int nt) {
  constexpr int64_t L = 16;
  const int64_t kc = s.k * s.c, c = s.c;
  parallel_for(nt, s.k, [&](int64_t ko) {
    for (int64_t c0 = 0; c0 < c; c0 += L) {
      const int64_t nl = std::min(L, c - c0);
      float g[9][L] = {};
      for (int64_t l = 0; l < nl; ++l)
        for (int tap = 0; tap < 9; ++tap) g[tap][l] = weight[(ko * c + c0 + l) * 9 + tap];
      float t[4][3][L];
      for (int j = 0; j < 3; ++j)
        for (int64_t l = 0; l < L; ++l) {
          const float g0 = g[j][l], g1 = g[3 + j][l], g2 = g[6 + j][l];
          t[0][j][l] = g0;
          t[1][j][l] = 0.5f * (g0 + g1 + g2);
          t[2][j][l] = 0.5f * (g0 - g1 + g2);
          t[3][j][l] = g2;
        }
      for (int r = 0; r < 4; ++r) {
        float q[4][L];
        for (int64_t l = 0; l < L; ++l) {
          const float t0 = t[r][0][l], t1 = t[r][1][l], t2 = t[r][2][l];
          q[0][l] = t0;
          q[1][l] = 0.5f * (t0 + t1 + t2);
          q[2][l] = 0.5f * (t0 - t1 + t2);
          q[3][l] = t2;
        }
        for (int col = 0; col < 4; ++col)
          std::memcpy(u + (r * 4 + col) * kc + ko * c + c0, q[col], sizeof(float) * nl);
      }
    }
  });
}

// Row `row` of a channel (w values) with its zero padding, split into its even and odd columns:
// ev[q] = padded[2q], od[q] = padded[2q + 1] for q < span, where padded[j] = row[j - pad_w]
// (zero outside the row). Exact copies: the AVX-512 form (masked loads, which read nothing
// outside the row, and two permutes per 32 values) gives the scalar form's values.
void split_row(const float* row, int64_t w, int64_t pad_w, int64_t span, float* ev, float* od) {
#if defined(__AVX512F__)
  const __m512i even_idx = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
  const __m512i odd_idx = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
  // padded[j0 + l] for l < 16 as a masked load of row[j0 - pad_w + l]: the lanes inside [0, w)
  // padded[j0 + l] for l < 16: row[j0 - pad_w + l] where that lies inside the row
  auto load16 = [&](int64_t j0) {
    return winograd::load_row_window(row, j0 - pad_w, winograd::row_window_mask(j0 - pad_w, w));
  };
  for (int64_t q0 = 0; q0 < span; q0 += 16) {
    const __m512 a = load16(2 * q0), b = load16(2 * q0 + 16);
    const int64_t n = std::min<int64_t>(16, span - q0);
    const __mmask16 m = static_cast<__mmask16>(n == 16 ? 0xFFFFu : (1u << n) - 1u);
    _mm512_mask_storeu_ps(ev + q0, m, _mm512_permutex2var_ps(a, even_idx, b));
    _mm512_mask_storeu_ps(od + q0, m, _mm512_permutex2var_ps(a, odd_idx, b));
  }
#else
  auto at = [&](int64_t ix) { return ix >= 0 && ix < w ? row[ix] : 0.0f; };
  for (int64_t q = 0; q < span; ++q) {
    ev[q] = at(2 * q - pad_w);
    od[q] = at(2 * q + 1 - pad_w);
  }
#endif
}

// V = B^T d B for `cols` tiles of one channel into v (xi stride xs): tile j's input rows i are
// (even[i][j], odd[i][j], even[i][j + 1], odd[i][j + 1]).
void transform_tiles(float* const even[4], float* const odd[4], int64_t cols, float* v, int64_t xs) {
  const float *e0 = even[0], *e1 = even[1], *e2 = even[2], *e3 = even[3];
  const float *o0 = odd[0], *o1 = odd[1], *o2 = odd[2], *o3 = odd[3];
#pragma omp simd
  for (int64_t j = 0; j < cols; ++j) {
    // d[i][.]: input row i of the tile; t = B^T d (down the rows), then V = t B (along them)
    float t[4][4];
    const float d0[4] = {e0[j], o0[j], e0[j + 1], o0[j + 1]};
    const float d1[4] = {e1[j], o1[j], e1[j + 1], o1[j + 1]};
    const float d2[4] = {e2[j], o2[j], e2[j + 1], o2[j + 1]};
    const float d3[4] = {e3[j], o3[j], e3[j + 1], o3[j + 1]};
    for (int q = 0; q < 4; ++q) {
      t[0][q] = d0[q] - d2[q];
      t[1][q] = d1[q] + d2[q];
      t[2][q] = d2[q] - d1[q];
      t[3][q] = d1[q] - d3[q];
    }
    for (int r = 0; r < 4; ++r) {
      v[(r * 4 + 0) * xs + j] = t[r][0] - t[r][2];
      v[(r * 4 + 1) * xs + j] = t[r][1] + t[r][2];
      v[(r * 4 + 2) * xs + j] = t[r][2] - t[r][1];
      v[(r * 4 + 3) * xs + j] = t[r][1] - t[r][3];
    }
  }
}

// V of channel ci for the block's tile rows [r0, r1) into v (xi stride xs). Column (r - r0) *
// span + tx holds tile tx of tile row r; the last column of each tile row (tx = tw) is junk that
// the products carry along and the output transform skips, so that one loop runs over the whole
// block. eo: scratch of 8 * (cols + 1) floats.
void transform_input_block(const WinogradShape& s, const Blocks& b, const float* x, int64_t ci, int64_t r0,
                           int64_t r1, float* eo, float* v, int64_t xs) {
  const int64_t span = b.tw + 1, cols = (r1 - r0) * span;
  float* even[4];
  float* odd[4];
  for (int i = 0; i < 4; ++i) {
    even[i] = eo + (2 * i) * (cols + 1);
    odd[i] = eo + (2 * i + 1) * (cols + 1);
    even[i][cols] = odd[i][cols] = 0.0f;
  }
  for (int64_t r = r0; r < r1; ++r) {
    const int64_t n = r / b.th, ty = r % b.th, at = (r - r0) * span;
    for (int i = 0; i < 4; ++i) {
      const int64_t iy = 2 * ty - s.pad_h + i;
      if (iy < 0 || iy >= s.h) {
        std::fill(even[i] + at, even[i] + at + span, 0.0f);
        std::fill(odd[i] + at, odd[i] + at + span, 0.0f);
      } else {
        split_row(x + ((n * s.c + ci) * s.h + iy) * s.w, s.w, s.pad_w, span, even[i] + at, odd[i] + at);
      }
    }
  }
  transform_tiles(even, odd, cols, v, xs);
}

// Y = A^T m A (+ bias) of one tile row of output channel ko from m (xi stride xs), written to y.
// rows: scratch of 4 * tw floats.
void transform_output_row(const WinogradShape& s, const float* m, int64_t xs, float bias, int64_t n,
                          int64_t ko, int64_t ty, int64_t tw, float* rows, float* y) {
  float* r0 = rows;
  float* r1 = rows + 2 * tw;
#pragma omp simd
  for (int64_t tx = 0; tx < tw; ++tx) {
    float a[4][4];
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) a[i][j] = m[(i * 4 + j) * xs + tx];
    float q[2][4];
    for (int j = 0; j < 4; ++j) {
      q[0][j] = a[0][j] + a[1][j] + a[2][j];
      q[1][j] = a[1][j] - a[2][j] - a[3][j];
    }
    r0[2 * tx] = q[0][0] + q[0][1] + q[0][2] + bias;
    r0[2 * tx + 1] = q[0][1] - q[0][2] - q[0][3] + bias;
    r1[2 * tx] = q[1][0] + q[1][1] + q[1][2] + bias;
    r1[2 * tx + 1] = q[1][1] - q[1][2] - q[1][3] + bias;
  }
  const int64_t oh = s.out_h(), ow = s.out_w();
  float* plane = y + (n * s.k + ko) * oh * ow;
  std::memcpy(plane + 2 * ty * ow, r0, sizeof(float) * ow);
  if (2 * ty + 1 < oh) std::memcpy(plane + (2 * ty + 1) * ow, r1, sizeof(float) * ow);
}

// dM = A dY A^T of the block's tile rows [r0, r1) of output channel ko into dm (xi stride xs),
// in V's columns: outputs past the edges and the junk columns are zero, so they add nothing. The
// two output rows of a tile row are split into even and odd columns (split_row, zero past ow),
// so tile tx's dY is (e0[tx], o0[tx]; e1[tx], o1[tx]). eo: scratch of 4 * (tw + 1) floats.
void transform_output_grad_block(const WinogradShape& s, const Blocks& b, const float* dy, int64_t ko, int64_t r0,
                                 int64_t r1, float* eo, float* dm, int64_t xs) {
  const int64_t oh = s.out_h(), ow = s.out_w(), span = b.tw + 1;
  float *e0 = eo, *o0 = eo + span, *e1 = eo + 2 * span, *o1 = eo + 3 * span;
  for (int64_t r = r0; r < r1; ++r) {
    const int64_t n = r / b.th, ty = r % b.th, at = (r - r0) * span;
    const float* plane = dy + (n * s.k + ko) * oh * ow;
    split_row(plane + 2 * ty * ow, ow, 0, span, e0, o0);
    if (2 * ty + 1 < oh) {
      split_row(plane + (2 * ty + 1) * ow, ow, 0, span, e1, o1);
    } else {
      std::fill(e1, e1 + span, 0.0f);
      std::fill(o1, o1 + span, 0.0f);
    }
    float* out = dm + at;
#pragma omp simd
    for (int64_t tx = 0; tx < span; ++tx) {
      const float a = e0[tx], bb = o0[tx], c = e1[tx], d = o1[tx];
      // rows of A dY: (a, bb), (a + c, bb + d), (a - c, bb - d), (-c, -d); each (p, q) times
      // A^T gives (p, p + q, p - q, -q)
      const float p[4] = {a, a + c, a - c, -c}, q[4] = {bb, bb + d, bb - d, -d};
      for (int i = 0; i < 4; ++i) {
        out[(i * 4 + 0) * xs + tx] = p[i];
        out[(i * 4 + 1) * xs + tx] = p[i] + q[i];
        out[(i * 4 + 2) * xs + tx] = p[i] - q[i];
        out[(i * 4 + 3) * xs + tx] = -q[i];
      }
    }
  }
}

// dweight[ko][ci] = G^T dU G for the 16 sums dU[xi][ko][ci], 16 input channels at a time (each
// plane's values for them are contiguous), then written out filter by filter.
void weight_grad_from_sums(const WinogradShape& s, const float* du, float* dweight, int nt) {
  constexpr int64_t L = 16;
  const int64_t kc = s.k * s.c;
  parallel_for(nt, s.k, [&](int64_t ko) {
    for (int64_t c0 = 0; c0 < s.c; c0 += L) {
      const int64_t nl = std::min(L, s.c - c0);
      float u[16][L] = {};
      for (int xi = 0; xi < 16; ++xi) std::memcpy(u[xi], du + xi * kc + ko * s.c + c0, sizeof(float) * nl);
      float t[3][4][L];
      for (int j = 0; j < 4; ++j)
        for (int64_t l = 0; l < L; ++l) {
          const float u0 = u[j][l], u1 = u[4 + j][l], u2 = u[8 + j][l], u3 = u[12 + j][l];
          t[0][j][l] = u0 + 0.5f * (u1 + u2);
          t[1][j][l] = 0.5f * (u1 - u2);
          t[2][j][l] = 0.5f * (u1 + u2) + u3;
        }
      float g[9][L];
      for (int i = 0; i < 3; ++i)
        for (int64_t l = 0; l < L; ++l) {
          const float t0 = t[i][0][l], t1 = t[i][1][l], t2 = t[i][2][l], t3 = t[i][3][l];
          g[i * 3 + 0][l] = t0 + 0.5f * (t1 + t2);
          g[i * 3 + 1][l] = 0.5f * (t1 - t2);
          g[i * 3 + 2][l] = 0.5f * (t1 + t2) + t3;
        }
      for (int64_t l = 0; l < nl; ++l)
        for (int tap = 0; tap < 9; ++tap) dweight[(ko * s.c + c0 + l) * 9 + tap] = g[tap][l];
    }
  });
}

// The form for winograd_driver.h.
struct F2x2 {
  static constexpr int64_t kTile = 2;
  static constexpr int kPositions = 16;
  static int64_t input_scratch(int64_t cols) { return 8 * (cols + 1); }
  static int64_t output_scratch(int64_t tw) { return 4 * tw; }
  static constexpr auto transform_weights = &detail::transform_weights;
  static constexpr auto transform_input_block = &detail::transform_input_block;
  static constexpr auto transform_output_row = &detail::transform_output_row;
  static constexpr auto transform_output_grad_block = &detail::transform_output_grad_block;
  static constexpr auto weight_grad_from_sums = &detail::weight_grad_from_sums;
};

}  // namespace

bool winograd_fits(const WinogradShape& s) {
  // Narrow images lose the gain to the junk columns and the edge tiles (ResNet-18's layer4, 7 x 9:
  // 0.68 of the direct multiplications, and slower than the products in bm_conv).
  return winograd_tiles_pay(s, 2, kMaxMultiplicationRatio);
}

void conv3x3_winograd(const WinogradShape& s, const float* x, const float* weight, const float* bias,
                      float* y) {
  winograd::forward<F2x2>(s, x, weight, bias, y);
}

bool winograd_weight_grad_pays(const WinogradShape& s) {
  const int64_t th = (s.out_h() + 1) / 2, tw = (s.out_w() + 1) / 2;
  return s.n * th * (tw + 1) >= kMinWeightGradColumns;
}

void conv3x3_winograd_weight_grad(const WinogradShape& s, const float* x, const float* dy, float* dweight) {
  winograd::weight_grad<F2x2>(s, x, dy, dweight);
}

}  // namespace ipress::kernels::detail
