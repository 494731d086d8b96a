// im2col/col2im: per kernel tap (c,i,j), the valid output-column range is computed once so the
// inner loop is a plain copy (memcpy when stride is 1) with zero fill only at the borders.
// A column range [p0, p1) lets callers work on tiles that stay in cache.
#include "im2col.h"

#include <algorithm>
#include <cstring>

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
}  // namespace

void im2col(const ColGeom& g, const float* x, float* col, int64_t ld, int64_t c0, int64_t c1,
            int64_t p0, int64_t p1) {
  if (p1 <= p0) return;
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
          } else {
            for (int64_t o = vlo; o < vhi; ++o) d[o] = src[o * g.sw];
          }
          for (int64_t o = vhi; o < b; ++o) d[o] = 0.0f;
        }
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
          } else {
            for (int64_t o = vlo; o < vhi; ++o) dst[o * g.sw] += sr[o];
          }
        }
      }
}

}  // namespace ipress::kernels::detail
