// im2col/col2im: per kernel tap (c,i,j), the valid output-column range is computed once so the
// inner loop is a plain copy (memcpy when stride is 1, AVX-512 even-element copy / add when it
// is 2) with zero fill only at the borders; stride-1 geometries whose output is as wide as the
// input copy each row of the column matrix in one piece (im2col_same_width).
// A column range [p0, p1) lets callers work on tiles that stay in cache.
#include "im2col.h"

#include <algorithm>
#include <cstring>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace ipress::kernels::detail {
namespace {
// Valid ow range [lo, hi) for tap offset off = j*dw - pw: 0 <= ow*sw + off < w.
inline void valid_range(int64_t off, int64_t sw, int64_t w, int64_t ow, int64_t& lo,
                        int64_t& hi) {
  lo = off >= 0 ? 0 : (-off + sw - 1) / sw;
  hi = (w - 1 - off) >= 0 ? (w - 1 - off) / sw + 1 : 0;
  lo = std::min(lo, ow);
  hi = std::max(lo, std::min(hi, ow));
}

// d[o] = s[2 * o] for o < n (stride-2 convolutions: ResNet's stem and downsampling layers). Only
// s[0 .. 2n-2] is read (masked loads for the last element pair of each vector and the tail).
inline void copy_stride2(float* d, const float* s, int64_t n) {
  int64_t o = 0;
#if defined(__AVX512F__)
  const __m512i even = _mm512_set_epi32(30, 28, 26, 24, 22, 20, 18, 16, 14, 12, 10, 8, 6, 4, 2, 0);
  for (; o + 16 <= n; o += 16) {
    const __m512 lo = _mm512_loadu_ps(s + 2 * o);
    const __m512 hi = _mm512_maskz_loadu_ps(0x7FFF, s + 2 * o + 16);
    _mm512_storeu_ps(d + o, _mm512_permutex2var_ps(lo, even, hi));
  }
  if (o < n) {
    const int64_t cnt = 2 * (n - o) - 1;  // elements s[2o .. 2n-2]
    const __mmask16 mlo = static_cast<__mmask16>(cnt >= 16 ? 0xFFFF : (1u << cnt) - 1u);
    const __mmask16 mhi = static_cast<__mmask16>(cnt > 16 ? (1u << (cnt - 16)) - 1u : 0u);
    const __m512 lo = _mm512_maskz_loadu_ps(mlo, s + 2 * o);
    const __m512 hi = _mm512_maskz_loadu_ps(mhi, s + 2 * o + 16);
    _mm512_mask_storeu_ps(d + o, static_cast<__mmask16>((1u << (n - o)) - 1u),
                          _mm512_permutex2var_ps(lo, even, hi));
    o = n;
  }
#endif
  for (; o < n; ++o) d[o] = s[2 * o];
}

// d[2 * o] += s[o] for o < n (col2im of stride-2 convolutions); only the even elements of
// d[0 .. 2n-2] are read or written (masked loads and stores).
inline void add_stride2(float* d, const float* s, int64_t n) {
  int64_t o = 0;
#if defined(__AVX512F__)
  // lane 2k of the spread vector takes s[k] (lo half) or s[8 + k] (hi half)
  const __m512i lo_idx = _mm512_set_epi32(0, 7, 0, 6, 0, 5, 0, 4, 0, 3, 0, 2, 0, 1, 0, 0);
  const __m512i hi_idx = _mm512_set_epi32(0, 15, 0, 14, 0, 13, 0, 12, 0, 11, 0, 10, 0, 9, 0, 8);
  constexpr __mmask16 kEven = 0x5555;
  for (; o < n; o += 16) {
    const int64_t r = std::min<int64_t>(16, n - o);
    const __m512 v = _mm512_maskz_loadu_ps(static_cast<__mmask16>((1u << r) - 1u), s + o);
    // even lanes k < r of the first 16 elements, k - 8 < r - 8 of the next 16
    const __mmask16 mlo = static_cast<__mmask16>(kEven & ((1u << (2 * std::min<int64_t>(r, 8))) - 1u));
    const __mmask16 mhi =
        static_cast<__mmask16>(r > 8 ? kEven & ((1u << (2 * (r - 8))) - 1u) : 0u);
    float* d0 = d + 2 * o;
    const __m512 a = _mm512_maskz_loadu_ps(mlo, d0);
    _mm512_mask_storeu_ps(d0, mlo, _mm512_add_ps(a, _mm512_permutexvar_ps(lo_idx, v)));
    if (mhi) {
      const __m512 b = _mm512_maskz_loadu_ps(mhi, d0 + 16);
      _mm512_mask_storeu_ps(d0 + 16, mhi, _mm512_add_ps(b, _mm512_permutexvar_ps(hi_idx, v)));
    }
  }
#endif
  for (; o < n; ++o) d[2 * o] += s[o];
}

// Stride-1 convolutions whose output is as wide as the input (3x3 pad 1 and the like): row
// (c,i,j) of the column matrix is the channel plane shifted by (i*dh - ph)*w + (j*dw - pw), so
// each row is one contiguous copy from its first to its last valid element, after which the
// few positions that wrapped around a row edge (ow < lo or ow >= hi) are zeroed.
void im2col_same_width(const ColGeom& g, const float* x, float* col, int64_t ld, int64_t c0,
                       int64_t c1, int64_t p0, int64_t p1) {
  const int64_t plane = g.h * g.w;
  for (int64_t c = c0; c < c1; ++c)
    for (int64_t i = 0; i < g.kh; ++i) {
      const int64_t ishift = i * g.dh - g.ph;
      const int64_t oh_lo = std::clamp<int64_t>(-ishift, 0, g.oh);
      const int64_t oh_hi = std::clamp<int64_t>(g.h - ishift, oh_lo, g.oh);
      for (int64_t j = 0; j < g.kw; ++j) {
        float* dst = col + ((c * g.kh + i) * g.kw + j) * ld - p0;
        const int64_t off = j * g.dw - g.pw;
        int64_t lo, hi;
        valid_range(off, 1, g.w, g.ow, lo, hi);
        int64_t a = p1, b = p1;  // copied range [a, b) of output positions
        if (oh_lo < oh_hi && lo < hi) {
          a = std::clamp(oh_lo * g.ow + lo, p0, p1);
          b = std::clamp((oh_hi - 1) * g.ow + hi, a, p1);
        }
        if (a == b) a = b = p1;
        if (a > p0) std::memset(dst + p0, 0, sizeof(float) * (a - p0));
        if (p1 > b) std::memset(dst + b, 0, sizeof(float) * (p1 - b));
        if (a == b) continue;
        // position p reads x[c * plane + p + ishift * w + off] (w == ow)
        std::memcpy(dst + a, x + (c * plane + ishift * g.w + off + a), sizeof(float) * (b - a));
        if (lo == 0 && hi == g.ow) continue;
        for (int64_t oh = a / g.ow, oh_end = (b - 1) / g.ow; oh <= oh_end; ++oh) {
          const int64_t r = oh * g.ow;
          for (int64_t p = std::max(a, r), e = std::min(b, r + lo); p < e; ++p) dst[p] = 0.0f;
          for (int64_t p = std::max(a, r + hi), e = std::min(b, r + g.ow); p < e; ++p)
            dst[p] = 0.0f;
        }
      }
    }
}

}  // namespace

void copy_strided(float* d, const float* s, int64_t n, int64_t stride) {
  if (n <= 0) return;
  if (stride == 1) std::memcpy(d, s, sizeof(float) * n);
  else if (stride == 2) copy_stride2(d, s, n);
  else for (int64_t o = 0; o < n; ++o) d[o] = s[o * stride];
}

void im2col(const ColGeom& g, const float* x, float* col, int64_t ld, int64_t c0, int64_t c1,
            int64_t p0, int64_t p1) {
  if (p1 <= p0) return;
  if (g.sh == 1 && g.sw == 1 && g.w == g.ow) {
    im2col_same_width(g, x, col, ld, c0, c1, p0, p1);
    return;
  }
  const int64_t oh0 = p0 / g.ow, oh1 = (p1 - 1) / g.ow;
  for (int64_t c = c0; c < c1; ++c)
    for (int64_t i = 0; i < g.kh; ++i)
      for (int64_t j = 0; j < g.kw; ++j) {
        float* dst = col + ((c * g.kh + i) * g.kw + j) * ld - p0;
        const int64_t off = j * g.dw - g.pw;
        int64_t lo, hi;
        valid_range(off, g.sw, g.w, g.ow, lo, hi);
        for (int64_t oh = oh0; oh <= oh1; ++oh) {
          const int64_t a = oh == oh0 ? p0 - oh * g.ow : 0;
          const int64_t b = oh == oh1 ? p1 - oh * g.ow : g.ow;
          float* d = dst + oh * g.ow;
          const int64_t ih = oh * g.sh - g.ph + i * g.dh;
          if (ih < 0 || ih >= g.h) {
            std::memset(d + a, 0, sizeof(float) * (b - a));
            continue;
          }
          const float* src = x + (c * g.h + ih) * g.w + off;
          const int64_t vlo = std::clamp(lo, a, b), vhi = std::clamp(hi, vlo, b);
          for (int64_t o = a; o < vlo; ++o) d[o] = 0.0f;
          if (g.sw == 1) {
            std::memcpy(d + vlo, src + vlo, sizeof(float) * (vhi - vlo));
          } else if (g.sw == 2) {
            copy_stride2(d + vlo, src + 2 * vlo, vhi - vlo);
          } else {
            for (int64_t o = vlo; o < vhi; ++o) d[o] = src[o * g.sw];
          }
          for (int64_t o = vhi; o < b; ++o) d[o] = 0.0f;
        }
      }
}

void im2col_1d(const ColGeom& g, const float* x, int64_t in_size, int64_t nb, float* col,
               int64_t ld, int64_t c0, int64_t c1) {
  const int64_t ow = g.ow, w = g.w;
  for (int64_t c = c0; c < c1; ++c)
    for (int64_t j = 0; j < g.kw; ++j) {
      // column p of image b reads x_b[c, p + off] where 0 <= p + off < w, else 0
      const int64_t off = j * g.dw - g.pw;
      float* dst = col + (c * g.kw + j) * ld;
      const float* src = x + c * w + off;
#if defined(__AVX512F__)
      for (int64_t p0 = 0; p0 < ow; p0 += 16) {
        const int64_t n = std::min<int64_t>(16, ow - p0);
        // lanes t < n whose source p0 + t + off lies in [0, w); masked-off lanes are not read
        const int64_t lo = std::clamp<int64_t>(-off - p0, 0, n);
        const int64_t hi = std::clamp<int64_t>(w - off - p0, lo, n);
        const __mmask16 load = static_cast<__mmask16>(((1u << hi) - 1u) & ~((1u << lo) - 1u));
        const __mmask16 store = static_cast<__mmask16>((1u << n) - 1u);
        for (int64_t b = 0; b < nb; ++b)
          _mm512_mask_storeu_ps(dst + b * ow + p0, store,
                                _mm512_maskz_loadu_ps(load, src + b * in_size + p0));
      }
#else
      int64_t lo, hi;
      valid_range(off, 1, w, ow, lo, hi);
      for (int64_t b = 0; b < nb; ++b) {
        float* d = dst + b * ow;
        const float* s = src + b * in_size;
        for (int64_t p = 0; p < lo; ++p) d[p] = 0.0f;
        for (int64_t p = lo; p < hi; ++p) d[p] = s[p];
        for (int64_t p = hi; p < ow; ++p) d[p] = 0.0f;
      }
#endif
    }
}

void col2im_add(const ColGeom& g, const float* col, int64_t ld, float* x, int64_t c0, int64_t c1,
                int64_t p0, int64_t p1) {
  if (p1 <= p0) return;
  const int64_t oh0 = p0 / g.ow, oh1 = (p1 - 1) / g.ow;
  for (int64_t c = c0; c < c1; ++c)
    for (int64_t i = 0; i < g.kh; ++i)
      for (int64_t j = 0; j < g.kw; ++j) {
        const float* s = col + ((c * g.kh + i) * g.kw + j) * ld - p0;
        const int64_t off = j * g.dw - g.pw;
        int64_t lo, hi;
        valid_range(off, g.sw, g.w, g.ow, lo, hi);
        for (int64_t oh = oh0; oh <= oh1; ++oh) {
          const int64_t ih = oh * g.sh - g.ph + i * g.dh;
          if (ih < 0 || ih >= g.h) continue;
          const int64_t a = oh == oh0 ? p0 - oh * g.ow : 0;
          const int64_t b = oh == oh1 ? p1 - oh * g.ow : g.ow;
          const int64_t vlo = std::clamp(lo, a, b), vhi = std::clamp(hi, vlo, b);
          const float* sr = s + oh * g.ow;
          float* dst = x + (c * g.h + ih) * g.w + off;
          if (g.sw == 1) {
            for (int64_t o = vlo; o < vhi; ++o) dst[o] += sr[o];
          } else if (g.sw == 2) {
            add_stride2(dst + 2 * vlo, sr + vlo, vhi - vlo);
          } else {
            for (int64_t o = vlo; o < vhi; ++o) dst[o * g.sw] += sr[o];
          }
        }
      }
}

}  // namespace ipress::kernels::detail
