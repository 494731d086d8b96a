// conv1d inference with bfloat16 weights packed once (kernels/conv.h, Bf16ConvWeights).
// Each output row m is a dot product of the weight row (c_in * k bfloat16, padded to 32) with
// each of the <= 16 output positions' im2col column (rounded to bfloat16 the same way), 32
// products per VDPBF16PS, float32 accumulators, one horizontal sum per output: the shape of
// gemm_small_n.h's dot form with half the weight bytes.
#include <omp.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "im2col.h"
#include "ipress/base/error.h"
#include "ipress/kernels/conv.h"
#include "parallel.h"
#include "workspace.h"

#if defined(__AVX512F__) && defined(__AVX512BF16__)
#include <immintrin.h>
#define IPRESS_CONV_BF16 1
#endif

namespace ipress::kernels {
namespace {

constexpr int64_t kMaxPositions = 16;

// float -> bfloat16, round to nearest even (NaN stays a quiet NaN), as VCVTNE2PS2BF16.
uint16_t to_bf16(float f) {
  uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  if ((u & 0x7fffffffu) > 0x7f800000u) return static_cast<uint16_t>((u >> 16) | 0x40u);
  u += 0x7fffu + ((u >> 16) & 1u);
  return static_cast<uint16_t>(u >> 16);
}

#if IPRESS_CONV_BF16
// out[r * N + n] = dot(A row m0 + r, bt row n) over kp bfloat16 values (kp a multiple of 32).
template <int N, int R>
void dot_rows(int64_t m0, int64_t kp, const uint16_t* A, const uint16_t* bt, float* out) {
  __m512 acc[R][N] = {};  // zero
  for (int64_t k = 0; k < kp; k += 32) {
    __m512bh a[R];
    for (int r = 0; r < R; ++r)
      a[r] = reinterpret_cast<__m512bh>(_mm512_loadu_si512(A + (m0 + r) * kp + k));
    for (int n = 0; n < N; ++n) {
      const __m512bh b = reinterpret_cast<__m512bh>(_mm512_loadu_si512(bt + n * kp + k));
      for (int r = 0; r < R; ++r) acc[r][n] = _mm512_dpbf16_ps(acc[r][n], a[r], b);
    }
  }
  for (int r = 0; r < R; ++r)
    for (int n = 0; n < N; ++n) out[r * N + n] = _mm512_reduce_add_ps(acc[r][n]);
}

// Rows [m_begin, m_end) of one image's output y (c_out, N) from bt (N, kp).
template <int N>
void rows_of(int64_t m_begin, int64_t m_end, const Bf16ConvWeights& w, const uint16_t* bt,
             const float* bias, float* y) {
  constexpr int R = N <= 4 ? 4 : N <= 8 ? 2 : 1;  // R * N accumulators <= 16
  float out[R * N];
  int64_t m = m_begin;
  auto store = [&](int64_t m0, int rows) {
    for (int r = 0; r < rows; ++r) {
      const float b = bias ? bias[m0 + r] : 0.0f;
      for (int n = 0; n < N; ++n) y[(m0 + r) * N + n] = out[r * N + n] + b;
    }
  };
  for (; m + R <= m_end; m += R) {
    dot_rows<N, R>(m, w.depth_padded, w.values.data(), bt, out);
    store(m, R);
  }
  for (; m < m_end; ++m) {
    dot_rows<N, 1>(m, w.depth_padded, w.values.data(), bt, out);
    store(m, 1);
  }
}

using RowsFn = void (*)(int64_t, int64_t, const Bf16ConvWeights&, const uint16_t*, const float*, float*);

template <size_t... I>
constexpr std::array<RowsFn, sizeof...(I)> rows_table(std::index_sequence<I...>) {
  return {&rows_of<int(I) + 1>...};
}
#endif

}  // namespace

bool conv1d_bf16_covers(const Conv1dShape& s) {
#if IPRESS_CONV_BF16
  return s.n >= 1 && s.out_l() >= 1 && s.out_l() <= kMaxPositions;
#else
  (void)s;
  return false;
#endif
}

Bf16ConvWeights pack_conv1d_weights_bf16(int64_t c_out, int64_t c_in, int64_t k, const float* weight) {
  if (c_out <= 0 || c_in <= 0 || k <= 0) throw Error("pack_conv1d_weights_bf16: sizes must be positive");
  Bf16ConvWeights w;
  w.c_out = c_out;
  w.c_in = c_in;
  w.k = k;
  const int64_t depth = c_in * k;
  w.depth_padded = (depth + 31) / 32 * 32;
  w.values.assign(static_cast<size_t>(c_out * w.depth_padded), 0);
  for (int64_t m = 0; m < c_out; ++m)
    for (int64_t d = 0; d < depth; ++d)
      w.values[static_cast<size_t>(m * w.depth_padded + d)] = to_bf16(weight[m * depth + d]);
  return w;
}

void conv1d_forward_bf16(const Conv1dShape& s, const float* x, const Bf16ConvWeights& w,
                         const float* bias, float* y) {
  check_shape(s, "conv1d_forward_bf16");
  if (s.c_out != w.c_out || s.c_in != w.c_in || s.k != w.k)
    throw Error("conv1d_forward_bf16: the packed weight is (" + std::to_string(w.c_out) + ", " +
                std::to_string(w.c_in) + ", " + std::to_string(w.k) + "), the convolution (" +
                std::to_string(s.c_out) + ", " + std::to_string(s.c_in) + ", " + std::to_string(s.k) + ")");
  if (!conv1d_bf16_covers(s))
    throw Error("conv1d_forward_bf16: not covered (needs AVX512_BF16 and at most 16 output positions, got " +
                std::to_string(s.out_l()) + ")");
#if IPRESS_CONV_BF16
  const int64_t ol = s.out_l(), depth = s.c_in * s.k, kp = w.depth_padded;
  const detail::ColGeom g = detail::geom(detail::as_2d(s));
  float* col = detail::workspace(detail::Slot::kCol, static_cast<size_t>(depth * ol));
  thread_local std::vector<uint16_t> bt_buffer;  // (workspace buffers hold floats)
  uint16_t* const bt = detail::line_aligned(bt_buffer, static_cast<size_t>(ol * kp));
  static constexpr auto table = rows_table(std::make_index_sequence<kMaxPositions>{});
  const RowsFn rows = table[static_cast<size_t>(ol - 1)];
  const int nt = detail::threads_for(2.0 * double(s.c_out) * double(kp) * double(ol), 1.0e6);
  for (int64_t img = 0; img < s.n; ++img) {
    detail::im2col(g, x + img * s.c_in * s.l, col, ol, 0, s.c_in);
    for (int64_t n = 0; n < ol; ++n) {
      uint16_t* b = bt + n * kp;
      for (int64_t d = 0; d < depth; ++d) b[d] = to_bf16(col[static_cast<size_t>(d * ol + n)]);
      std::fill(b + depth, b + kp, uint16_t(0));
    }
    float* yi = y + img * s.c_out * ol;
    const uint16_t* btp = bt;
    if (nt <= 1) {
      rows(0, s.c_out, w, btp, bias, yi);
      continue;
    }
    // Blocks of 16 rows (whole R-blocks for every N): each output's sum is the same on any thread.
#pragma omp parallel for num_threads(nt) schedule(static)
    for (int64_t m0 = 0; m0 < s.c_out; m0 += 16) rows(m0, std::min<int64_t>(s.c_out, m0 + 16), w, btp, bias, yi);
  }
#else
  (void)x;
  (void)bias;
  (void)y;
#endif
}

}  // namespace ipress::kernels
