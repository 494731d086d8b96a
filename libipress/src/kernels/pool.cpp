// Fast pooling: planes (n, c) in parallel; per output row the valid kernel columns are computed
// once so the inner loops carry no bounds tests. Max pooling's interior columns run 16 outputs
// at a time (AVX-512 gathers; the scalar loop's select chain was ~29 ns per output). Same tie/NaN rule as the naive twin (first
// maximum wins, NaN propagates); results are bitwise identical for any thread count.
#include <omp.h>
#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>

#include "check.h"
#include "ipress/kernels/pool.h"
#include "parallel.h"
#include "parallel_sum.h"

namespace ipress::kernels {
namespace {

int threads(const Pool2dShape& s) {
  return detail::threads_for(double(s.n) * s.c * s.h * s.w, 1.0e5);
}

struct Window {
  int64_t h0, h1, w0, w1;  // clipped to the input
};

inline Window window(const Pool2dShape& s, int64_t oh, int64_t ow) {
  const int64_t hs = oh * s.stride_h - s.pad_h, ws = ow * s.stride_w - s.pad_w;
  return {std::max<int64_t>(hs, 0), std::min(hs + s.kh, s.h), std::max<int64_t>(ws, 0),
          std::min(ws + s.kw, s.w)};
}

#if defined(__AVX512F__)
// Max pooling of output columns [ow0, ow0 + 16) (lanes in `lanes`) of row oh, every kernel
// column in bounds: 16 outputs at once, the candidates visited in the scalar code's order (rows
// h0..h1, then kernel columns), so the first maximum / last NaN rule gives the same result.
void max_pool_row16(const Pool2dShape& s, const float* xp, int64_t h0, int64_t h1, int64_t ow0,
                    __mmask16 lanes, float* y, int64_t* argmax) {
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m512i col0 = _mm512_sub_epi32(
      _mm512_mullo_epi32(_mm512_add_epi32(_mm512_set1_epi32(int(ow0)), lane), _mm512_set1_epi32(int(s.stride_w))),
      _mm512_set1_epi32(int(s.pad_w)));
  __m512 best = _mm512_set1_ps(-std::numeric_limits<float>::infinity());
  __m512i best_i = _mm512_add_epi32(col0, _mm512_set1_epi32(int(h0 * s.w)));
  for (int64_t ih = h0; ih < h1; ++ih) {
    const float* row = xp + ih * s.w;
    const __m512i row_i = _mm512_add_epi32(col0, _mm512_set1_epi32(int(ih * s.w)));
    for (int64_t j = 0; j < s.kw; ++j) {
      const __m512i col = _mm512_add_epi32(col0, _mm512_set1_epi32(int(j)));
      const __m512 v = _mm512_mask_i32gather_ps(best, lanes, col, row, 4);
      const __mmask16 take =
          _mm512_cmp_ps_mask(v, best, _CMP_GT_OQ) | _mm512_cmp_ps_mask(v, v, _CMP_UNORD_Q);
      best = _mm512_mask_blend_ps(take, best, v);
      best_i = _mm512_mask_blend_epi32(take, best_i, _mm512_add_epi32(row_i, _mm512_set1_epi32(int(j))));
    }
  }
  _mm512_mask_storeu_ps(y, lanes, best);
  if (argmax) {
    _mm512_mask_storeu_epi64(argmax, static_cast<__mmask8>(lanes & 0xFF),
                             _mm512_cvtepi32_epi64(_mm512_castsi512_si256(best_i)));
    _mm512_mask_storeu_epi64(argmax + 8, static_cast<__mmask8>(lanes >> 8),
                             _mm512_cvtepi32_epi64(_mm512_extracti64x4_epi64(best_i, 1)));
  }
}
#endif

}  // namespace

void max_pool2d_forward(const Pool2dShape& s, const float* x, float* y, int64_t* argmax) {
  check_shape(s, "max_pool2d_forward", true);
  const int64_t OH = s.out_h(), OW = s.out_w();
  // Interior output columns [owa, owb): the whole kernel row lies inside the input.
  const int64_t owa = std::min(OW, (s.pad_w + s.stride_w - 1) / s.stride_w);
  const int64_t last = s.w - s.kw + s.pad_w;  // ow * stride_w <= last for interior columns
  const int64_t owb = last < 0 ? owa : std::clamp(last / s.stride_w + 1, owa, OW);
#if defined(__AVX512F__)
  const bool vector = s.h * s.w < (int64_t(1) << 30);  // int32 gather indices
#else
  const bool vector = false;
#endif
  detail::parallel_for(threads(s), s.n * s.c, [&](int64_t p) {
    const float* xp = x + p * s.h * s.w;
    for (int64_t oh = 0; oh < OH; ++oh)
      for (int64_t ow = 0; ow < OW; ++ow) {
#if defined(__AVX512F__)
        if (vector && ow == owa && owb > owa) {
          const Window wd = window(s, oh, ow);
          for (int64_t o = owa; o < owb; o += 16) {
            const int64_t cnt = std::min<int64_t>(16, owb - o);
            const int64_t at = (p * OH + oh) * OW + o;
            max_pool_row16(s, xp, wd.h0, wd.h1, o, static_cast<__mmask16>((1u << cnt) - 1u), y + at,
                           argmax ? argmax + at : nullptr);
          }
          ow = owb - 1;
          continue;
        }
#endif
        const Window wd = window(s, oh, ow);
        float best = -std::numeric_limits<float>::infinity();
        int64_t best_i = wd.h0 * s.w + wd.w0;
        for (int64_t ih = wd.h0; ih < wd.h1; ++ih)
          for (int64_t iw = wd.w0; iw < wd.w1; ++iw) {
            // branch-free select (random data makes a branch here mispredict constantly)
            const float v = xp[ih * s.w + iw];
            const bool take = v > best || v != v;
            best = take ? v : best;
            best_i = take ? ih * s.w + iw : best_i;
          }
        y[(p * OH + oh) * OW + ow] = best;
        if (argmax) argmax[(p * OH + oh) * OW + ow] = best_i;
      }
  });
}

void max_pool2d_backward(const Pool2dShape& s, const float* dy, const int64_t* argmax, float* dx) {
  check_shape(s, "max_pool2d_backward", true);
  const int64_t OHW = s.out_h() * s.out_w(), HW = s.h * s.w;
  std::atomic<bool> bad{false};
  detail::parallel_for(threads(s), s.n * s.c, [&](int64_t p) {
    float* dxp = dx + p * HW;
    std::fill(dxp, dxp + HW, 0.0f);
    for (int64_t o = 0; o < OHW; ++o) {
      const int64_t i = argmax[p * OHW + o];
      if (i < 0 || i >= HW) {
        bad.store(true, std::memory_order_relaxed);
        continue;
      }
      dxp[i] += dy[p * OHW + o];
    }
  });
  detail::require(!bad.load(), "max_pool2d_backward: argmax index out of range (not from forward?)");
}

void avg_pool2d_forward(const Pool2dShape& s, const float* x, float* y) {
  check_shape(s, "avg_pool2d_forward", false);
  const int64_t OH = s.out_h(), OW = s.out_w();
  detail::parallel_for(threads(s), s.n * s.c, [&](int64_t p) {
    const float* xp = x + p * s.h * s.w;
    for (int64_t oh = 0; oh < OH; ++oh)
      for (int64_t ow = 0; ow < OW; ++ow) {
        const Window wd = window(s, oh, ow);
        // count_include_pad: the window clipped to the padded extent
        const int64_t hs = oh * s.stride_h - s.pad_h, ws = ow * s.stride_w - s.pad_w;
        const int64_t count = (std::min(hs + s.kh, s.h + s.pad_h) - hs) *
                              (std::min(ws + s.kw, s.w + s.pad_w) - ws);
        double acc = 0.0;
        for (int64_t ih = wd.h0; ih < wd.h1; ++ih)
          for (int64_t iw = wd.w0; iw < wd.w1; ++iw) acc += xp[ih * s.w + iw];
        y[(p * OH + oh) * OW + ow] = static_cast<float>(acc / count);
      }
  });
}

void avg_pool2d_backward(const Pool2dShape& s, const float* dy, float* dx) {
  check_shape(s, "avg_pool2d_backward", false);
  const int64_t OH = s.out_h(), OW = s.out_w(), HW = s.h * s.w;
  detail::parallel_for(threads(s), s.n * s.c, [&](int64_t p) {
    float* dxp = dx + p * HW;
    std::fill(dxp, dxp + HW, 0.0f);
    for (int64_t oh = 0; oh < OH; ++oh)
      for (int64_t ow = 0; ow < OW; ++ow) {
        const Window wd = window(s, oh, ow);
        const int64_t hs = oh * s.stride_h - s.pad_h, ws = ow * s.stride_w - s.pad_w;
        const int64_t count = (std::min(hs + s.kh, s.h + s.pad_h) - hs) *
                              (std::min(ws + s.kw, s.w + s.pad_w) - ws);
        const float g = dy[(p * OH + oh) * OW + ow] / static_cast<float>(count);
        for (int64_t ih = wd.h0; ih < wd.h1; ++ih)
          for (int64_t iw = wd.w0; iw < wd.w1; ++iw) dxp[ih * s.w + iw] += g;
      }
  });
}

}  // namespace ipress::kernels
