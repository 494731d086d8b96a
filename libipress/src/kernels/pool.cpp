// Fast pooling: planes (n, c) in parallel; per output row the valid kernel columns are computed
// once so the inner loops carry no bounds tests. Same tie/NaN rule as the naive twin (first
// maximum wins, NaN propagates); results are bitwise identical for any thread count.
#include <omp.h>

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
  return omp_in_parallel() ? 1 : detail::threads_for(double(s.n) * s.c * s.h * s.w, 1.0e5);
}

struct Window {
  int64_t h0, h1, w0, w1;  // clipped to the input
};

inline Window window(const Pool2dShape& s, int64_t oh, int64_t ow) {
  const int64_t hs = oh * s.stride_h - s.pad_h, ws = ow * s.stride_w - s.pad_w;
  return {std::max<int64_t>(hs, 0), std::min(hs + s.kh, s.h), std::max<int64_t>(ws, 0),
          std::min(ws + s.kw, s.w)};
}

}  // namespace

void max_pool2d_forward(const Pool2dShape& s, const float* x, float* y, int64_t* argmax) {
  check_shape(s, "max_pool2d_forward", true);
  const int64_t OH = s.out_h(), OW = s.out_w();
  detail::parallel_for(threads(s), s.n * s.c, [&](int64_t p) {
    const float* xp = x + p * s.h * s.w;
    for (int64_t oh = 0; oh < OH; ++oh)
      for (int64_t ow = 0; ow < OW; ++ow) {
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
