// Reference pooling: direct loops, one thread.
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "ipress/base/error.h"
#include "ipress/kernels/naive.h"
#include "ipress/kernels/pool.h"

namespace ipress::kernels {

void check_shape(const Pool2dShape& s, const char* op, bool is_max) {
  const bool ok = s.n > 0 && s.c > 0 && s.h > 0 && s.w > 0 && s.kh > 0 && s.kw > 0 &&
                  s.stride_h > 0 && s.stride_w > 0 && s.pad_h >= 0 && s.pad_w >= 0 &&
                  2 * s.pad_h <= s.kh && 2 * s.pad_w <= s.kw;
  if (!ok || s.out_h() <= 0 || s.out_w() <= 0)
    throw Error(std::string(op) + ": invalid shape x (" + std::to_string(s.n) + "," +
                std::to_string(s.c) + "," + std::to_string(s.h) + "x" + std::to_string(s.w) +
                "), kernel " + std::to_string(s.kh) + "x" + std::to_string(s.kw) + ", stride " +
                std::to_string(s.stride_h) + "x" + std::to_string(s.stride_w) + ", pad " +
                std::to_string(s.pad_h) + "x" + std::to_string(s.pad_w) +
                " (pad must be <= kernel/2 and the output non-empty)");
  (void)is_max;
}

void max_pool2d_forward_naive(const Pool2dShape& s, const float* x, float* y, int64_t* argmax) {
  check_shape(s, "max_pool2d_forward_naive", true);
  const int64_t OH = s.out_h(), OW = s.out_w();
  for (int64_t p = 0; p < s.n * s.c; ++p) {
    const float* xp = x + p * s.h * s.w;
    for (int64_t oh = 0; oh < OH; ++oh)
      for (int64_t ow = 0; ow < OW; ++ow) {
        float best = -std::numeric_limits<float>::infinity();
        int64_t best_i = -1;
        for (int64_t i = 0; i < s.kh; ++i) {
          const int64_t ih = oh * s.stride_h - s.pad_h + i;
          if (ih < 0 || ih >= s.h) continue;
          for (int64_t j = 0; j < s.kw; ++j) {
            const int64_t iw = ow * s.stride_w - s.pad_w + j;
            if (iw < 0 || iw >= s.w) continue;
            const float v = xp[ih * s.w + iw];
            // PyTorch's rule: start at the first in-bounds index, take v if v > best or NaN.
            if (best_i < 0) best_i = ih * s.w + iw;
            if (v > best || std::isnan(v)) {
              best = v;
              best_i = ih * s.w + iw;
            }
          }
        }
        y[(p * OH + oh) * OW + ow] = best;
        if (argmax) argmax[(p * OH + oh) * OW + ow] = best_i;
      }
  }
}

void max_pool2d_backward_naive(const Pool2dShape& s, const float* dy, const int64_t* argmax,
                               float* dx) {
  check_shape(s, "max_pool2d_backward_naive", true);
  const int64_t OH = s.out_h(), OW = s.out_w(), HW = s.h * s.w;
  std::fill(dx, dx + s.n * s.c * HW, 0.0f);
  for (int64_t p = 0; p < s.n * s.c; ++p)
    for (int64_t o = 0; o < OH * OW; ++o) {
      const int64_t i = argmax[p * OH * OW + o];
      if (i < 0 || i >= HW) throw Error("max_pool2d_backward_naive: argmax index out of range");
      dx[p * HW + i] += dy[p * OH * OW + o];
    }
}

namespace {
// PyTorch's divisor with count_include_pad=true: the window clipped to the padded extent.
inline int64_t window_count(const Pool2dShape& s, int64_t oh, int64_t ow) {
  const int64_t h0 = oh * s.stride_h - s.pad_h, w0 = ow * s.stride_w - s.pad_w;
  const int64_t h1 = std::min(h0 + s.kh, s.h + s.pad_h), w1 = std::min(w0 + s.kw, s.w + s.pad_w);
  return (h1 - h0) * (w1 - w0);
}
}  // namespace

void avg_pool2d_forward_naive(const Pool2dShape& s, const float* x, float* y) {
  check_shape(s, "avg_pool2d_forward_naive", false);
  const int64_t OH = s.out_h(), OW = s.out_w();
  for (int64_t p = 0; p < s.n * s.c; ++p) {
    const float* xp = x + p * s.h * s.w;
    for (int64_t oh = 0; oh < OH; ++oh)
      for (int64_t ow = 0; ow < OW; ++ow) {
        double acc = 0.0;
        for (int64_t i = 0; i < s.kh; ++i) {
          const int64_t ih = oh * s.stride_h - s.pad_h + i;
          if (ih < 0 || ih >= s.h) continue;
          for (int64_t j = 0; j < s.kw; ++j) {
            const int64_t iw = ow * s.stride_w - s.pad_w + j;
            if (iw >= 0 && iw < s.w) acc += xp[ih * s.w + iw];
          }
        }
        y[(p * OH + oh) * OW + ow] = static_cast<float>(acc / window_count(s, oh, ow));
      }
  }
}

void avg_pool2d_backward_naive(const Pool2dShape& s, const float* dy, float* dx) {
  check_shape(s, "avg_pool2d_backward_naive", false);
  const int64_t OH = s.out_h(), OW = s.out_w(), HW = s.h * s.w;
  std::fill(dx, dx + s.n * s.c * HW, 0.0f);
  for (int64_t p = 0; p < s.n * s.c; ++p)
    for (int64_t oh = 0; oh < OH; ++oh)
      for (int64_t ow = 0; ow < OW; ++ow) {
        const float g = dy[(p * OH + oh) * OW + ow] / static_cast<float>(window_count(s, oh, ow));
        for (int64_t i = 0; i < s.kh; ++i) {
          const int64_t ih = oh * s.stride_h - s.pad_h + i;
          if (ih < 0 || ih >= s.h) continue;
          for (int64_t j = 0; j < s.kw; ++j) {
            const int64_t iw = ow * s.stride_w - s.pad_w + j;
            if (iw >= 0 && iw < s.w) dx[p * HW + ih * s.w + iw] += g;
          }
        }
      }
}

}  // namespace ipress::kernels
