// Fast convolutions: im2col + gemm; stride-1 convolutions with wide outputs pack the GEMM's
// panels from a zero-padded copy of the image instead (forward and weight gradient,
// uses_padded_rows), and forwards with few output channels read that copy (in stride x stride
// phase planes for strided kernels) in place at narrower widths too (uses_padded_rows_forward).
// Batching: images are processed in groups of bg so that each gemm has about kTargetCols output
// columns (deep ResNet stages have only 63-252 output pixels per image, too few for an
// efficient gemm on their own). Threading: when the groups split evenly over the threads, the
// threads take whole groups (dynamically scheduled) with serial gemms (no synchronisation
// inside); otherwise (batch 1, odd batches, and backward passes whose whole batch has at most
// kWholeBatchCols columns) groups run one after another with im2col and gemm parallel inside.
// Weight gradients are summed per group and reduced in group order (per thread, in thread order,
// when the per-group parts would exceed kGroupPartialFloats): deterministic for a given thread
// count, equal to other thread counts up to float rounding.
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <string>
#include <vector>

#include "gemm_avx512.h"
#include "gemm_bf16.h"
#include "im2col.h"
#include "ipress/base/error.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"
#include "parallel.h"
#include "parallel_sum.h"
#include "winograd.h"
#include "workspace.h"

namespace ipress::kernels {
namespace {

using detail::as_2d;
using detail::ColGeom;
using detail::geom;
using detail::Slot;
using detail::workspace;

constexpr int64_t kTargetCols = 512;       // gemm columns to aim for when batching images
constexpr int64_t kTileFloats = 256 * 1024;  // column-tile budget (1 MiB): stays in L2

struct Plan {
  int nt = 1;        // threads for the whole call
  int64_t bg = 1;    // images per group
  int64_t groups = 1;
  int64_t tile = 1;  // columns per tile when a group is one image (tile == cols: untiled)
  bool parallel_groups = false;  // true: threads own whole groups
};

Plan make_plan(int64_t N, int64_t cols, int64_t rows, double flops_per_image) {
  Plan p;
  p.nt = detail::threads_for(flops_per_image * N, 4.0e6);
  const int64_t tile_cols = std::clamp<int64_t>(kTileFloats / rows, 256, 4096);
  if (cols > tile_cols + tile_cols / 2) {
    // Large images: one image per group, its columns in cache-sized tiles.
    const int64_t tiles = (cols + tile_cols - 1) / tile_cols;
    p.tile = (cols + tiles - 1) / tiles;
    p.bg = 1;
  } else {
    p.tile = cols;
    const int64_t want = std::min<int64_t>(std::max<int64_t>(1, (kTargetCols + cols - 1) / cols),
                                           std::max<int64_t>(1, N / p.nt));
    p.bg = want;
    if (p.nt > 1) {
      for (int64_t b = want; b >= 1; --b)
        if (((N + b - 1) / b) % p.nt == 0) {
          p.bg = b;
          break;
        }
    }
  }
  p.groups = (N + p.bg - 1) / p.bg;
  p.parallel_groups = p.nt > 1 && (p.groups % p.nt == 0 || p.groups >= 4 * p.nt);
  return p;
}

struct PaddedImage {
  const float* data;
  const std::vector<int64_t>* offsets;  // per column-matrix row
  int64_t pw, n;                        // padded width, columns oh * pw
};

// Stride-1 convolutions with wide outputs skip im2col: the image is copied once with its zero
// padding (cin x PH x PW), in which row (c, ky, kx) of the column matrix, laid out on the padded
// width (output pixel (oy, ox) at column oy * PW + ox), is the contiguous run starting at
// c*PH*PW + ky*dh*PW + kx*dw; the products read it there (gemm_avx512_rows, or
// gemm_bf16_rows at kMedium). They cover PW - ow junk columns per output row (dropped from y;
// zero in dy for the weight gradient), so this is used only when they are few (ow >= 32:
// <= 6 %). AVX-512 builds.
bool uses_padded_rows(const ColGeom& g, int64_t cout) {
  return detail::kHaveGemmAvx512 && g.sh == 1 && g.sw == 1 && !g.identity() && g.ow >= 32 &&
         cout >= 2;
}

// The forward reads the padded image for narrower outputs and for strided convolutions too.
// With stride s the padded image is split into s x s phase planes (phase (py, px) holds the
// padded pixels (i*s + py, j*s + px), PHs x PWs = ceil(PH / s) x ceil(PW / s)), in which row
// (c, ky, kx) is again one contiguous run: phase ((ky*dh) % s, (kx*dw) % s) of channel c from
// ((ky*dh) / s, (kx*dw) / s), output (oy, ox) at column oy * PWs + ox. The forward's sums run
// over the column matrix's rows, whose values at the real columns are im2col's, so it gives
// im2col's bits (tested); the weight gradient sums over the columns, junk ones included, so
// it keeps the rule above and its bits. Used when the product reads its B operand in place
// (float32, cout <= gemm_direct_max_m(): no copy of the column matrix at all; with more output
// channels the product packs B anyway, and im2col's grouped images, which have no junk
// columns, were faster in bm_conv), the junk columns are at most 1/8 of them and an image has
// at least 256 columns; not for 1x1 kernels (their im2col is a strided copy).
bool uses_padded_rows_forward(const ColGeom& g, int64_t cout) {
  if (uses_padded_rows(g, cout)) return true;
  if (!detail::kHaveGemmAvx512 || g.sh != g.sw || g.kh * g.kw == 1 || cout < 2 ||
      cout > detail::gemm_direct_max_m() || bf16_matmul_active())  // bfloat16 B is packed
    return false;
  const int64_t pws = (g.w + 2 * g.pw + g.sw - 1) / g.sw;
  return (pws - g.ow) * 8 <= pws && g.oh * pws >= 256;
}

// The row-offset product at the current matmul precision.
void rows_product(int nt, bool trans_b, int64_t M, int64_t N, int64_t K, const float* A,
                  int64_t lda, const PaddedImage& xp, float beta, float* C, int64_t ldc) {
  if (bf16_matmul_active())
    detail::gemm_bf16_rows(nt, trans_b, M, N, K, 1.0f, A, lda, xp.data, xp.offsets->data(), beta,
                           C, ldc);
  else
    detail::gemm_avx512_rows(nt, trans_b, M, N, K, 1.0f, A, lda, xp.data, xp.offsets->data(),
                             beta, C, ldc);
}

// The padded copy of image xn (workspace kCol), in s x s phase planes for stride s = g.sw
// (g.sh == g.sw; one plane, the padded image itself, at stride 1), and the column-matrix row
// offsets into it.
PaddedImage pad_image(const ColGeom& g, const float* xn, int inner) {
  const int64_t s = g.sw;
  const int64_t PH = g.h + 2 * g.ph, PW = g.w + 2 * g.pw;
  const int64_t PHs = (PH + s - 1) / s, PWs = (PW + s - 1) / s, plane = PHs * PWs;
  const int64_t chan = s * s * plane;
  // The last rows run up to ((kw - 1) * dw) / s floats past the last plane: zero slack.
  const int64_t slack = (g.kw - 1) * g.dw / s;
  float* xp = workspace(Slot::kCol, static_cast<std::size_t>(g.c * chan + slack));
  detail::parallel_for(inner, g.c, [&](int64_t c) {
    const float* xc = xn + c * g.h * g.w;
    if (s == 1) {
      float* d = xp + c * plane;
      std::fill(d, d + g.ph * PW, 0.0f);
      for (int64_t iy = 0; iy < g.h; ++iy) {
        float* row = d + (g.ph + iy) * PW;
        std::fill(row, row + g.pw, 0.0f);
        std::memcpy(row + g.pw, xc + iy * g.w, sizeof(float) * g.w);
        std::fill(row + g.pw + g.w, row + PW, 0.0f);
      }
      std::fill(d + (g.ph + g.h) * PW, d + plane, 0.0f);
      return;
    }
    for (int64_t py = 0; py < s; ++py)
      for (int64_t px = 0; px < s; ++px) {
        float* d = xp + c * chan + (py * s + px) * plane;
        // phase column j holds padded column j*s + px, image column j*s + px - pw
        const int64_t j0 = std::clamp<int64_t>((g.pw - px + s - 1) / s, 0, PWs);
        const int64_t j1 = std::clamp<int64_t>((g.pw + g.w - px + s - 1) / s, j0, PWs);
        for (int64_t i = 0; i < PHs; ++i) {
          float* row = d + i * PWs;
          const int64_t iy = i * s + py - g.ph;
          if (iy < 0 || iy >= g.h) {
            std::fill(row, row + PWs, 0.0f);
            continue;
          }
          std::fill(row, row + j0, 0.0f);  // phase column j: image column j * s + px - pw
          detail::copy_strided(row + j0, xc + iy * g.w + j0 * s + px - g.pw, j1 - j0, s);
          std::fill(row + j1, row + PWs, 0.0f);
        }
      }
  });
  std::fill(xp + g.c * chan, xp + g.c * chan + slack, 0.0f);
  thread_local std::vector<int64_t> offsets;
  const int64_t rows = g.rows(), taps = g.kh * g.kw;
  offsets.resize(static_cast<std::size_t>(rows));
  for (int64_t r = 0; r < rows; ++r) {
    const int64_t c = r / taps, t = r % taps;
    const int64_t oy = (t / g.kw) * g.dh, ox = (t % g.kw) * g.dw;
    offsets[static_cast<std::size_t>(r)] =
        c * chan + ((oy % s) * s + ox % s) * plane + (oy / s) * PWs + ox / s;
  }
  return {xp, &offsets, PWs, g.oh * PWs};
}

// y (cout, oh, ow) of one image xn with uses_padded_rows_forward's method, inner threads.
// bias_in_product: the bias starts the product's sums (C filled with it, beta = 1), as the
// untiled im2col path adds it; otherwise it is added to the finished sums, as the grouped path
// does. (The two differ in rounding when K spans several blocks; each caller keeps the order
// its shape had before it read the padded image.)
void conv_forward_padded(const ColGeom& g, int64_t cout, const float* xn, const float* weight,
                         const float* bias, bool bias_in_product, float* yn, int inner) {
  const PaddedImage xp = pad_image(g, xn, inner);
  float* out = workspace(Slot::kTemp, static_cast<std::size_t>(cout * xp.n));
  const bool in_product = bias && bias_in_product;
  if (in_product)
    detail::parallel_for(inner, cout, [&](int64_t co) {
      std::fill(out + co * xp.n, out + (co + 1) * xp.n, bias[co]);
    });
  rows_product(inner, false, cout, xp.n, g.rows(), weight, g.rows(), xp, in_product ? 1.0f : 0.0f,
               out, xp.n);
  detail::parallel_for(inner, cout, [&](int64_t co) {
    const float bv = bias && !in_product ? bias[co] : 0.0f;
    for (int64_t oy = 0; oy < g.oh; ++oy) {
      const float* s = out + co * xp.n + oy * xp.pw;
      float* d = yn + (co * g.oh + oy) * g.ow;
      if (in_product) std::memcpy(d, s, sizeof(float) * g.ow);
      else for (int64_t ox = 0; ox < g.ow; ++ox) d[ox] = s[ox] + bv;
    }
  });
}

// dw (cout, rows) = beta * dw + dy (cout, oh*ow) x col(xn)^T with uses_padded_rows's method.
void conv_weight_grad_padded(const ColGeom& g, int64_t cout, const float* xn, const float* dyn,
                             float beta, float* dw, int inner) {
  const PaddedImage xp = pad_image(g, xn, inner);
  float* dyp = workspace(Slot::kTemp, static_cast<std::size_t>(cout * xp.n));
  detail::parallel_for(inner, cout, [&](int64_t co) {
    for (int64_t oy = 0; oy < g.oh; ++oy) {
      float* d = dyp + co * xp.n + oy * xp.pw;
      std::memcpy(d, dyn + (co * g.oh + oy) * g.ow, sizeof(float) * g.ow);
      std::fill(d + g.ow, d + xp.pw, 0.0f);
    }
  });
  rows_product(inner, true, cout, g.rows(), xp.n, dyp, xp.n, xp, beta, dw, g.rows());
}

void gemm_nt(int nt, bool ta, bool tb, int64_t M, int64_t N, int64_t K, const float* A,
             int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  if (nt <= 1) gemm_serial(ta, tb, M, N, K, 1.0f, A, lda, B, ldb, beta, C, ldc);
  else gemm(ta, tb, M, N, K, 1.0f, A, lda, B, ldb, beta, C, ldc);
}

// Column matrix of whole images [b0, b0+nb) with row stride nb*cols.
float* columns(const ColGeom& g, const float* x, int64_t b0, int64_t nb, int inner) {
  const int64_t cols = g.cols(), in_size = g.c * g.h * g.w;
  float* col = workspace(Slot::kCol, static_cast<std::size_t>(g.rows() * nb * cols));
  if (detail::im2col_1d_applies(g)) {
    detail::parallel_for(inner, g.c, [&](int64_t c) {
      detail::im2col_1d(g, x + b0 * in_size, in_size, nb, col, nb * cols, c, c + 1);
    });
    return col;
  }
  for (int64_t b = 0; b < nb; ++b) {
    const float* xb = x + (b0 + b) * in_size;
    detail::parallel_for(inner, g.c, [&](int64_t c) {
      detail::im2col(g, xb, col + b * cols, nb * cols, c, c + 1);
    });
  }
  return col;
}

// Column tile [p0, p1) of one image xn; returns the matrix and sets its row stride ld.
// For a 1x1/stride-1 convolution the image itself is the column matrix.
const float* column_tile(const ColGeom& g, const float* xn, int64_t p0, int64_t p1, int inner,
                         int64_t& ld) {
  if (g.identity()) {
    ld = g.cols();
    return xn + p0;
  }
  ld = p1 - p0;
  float* col = workspace(Slot::kCol, static_cast<std::size_t>(g.rows() * ld));
  if (p0 == 0 && p1 == g.cols() && detail::im2col_1d_applies(g)) {  // a whole 1-D image (batch-1 U-Net)
    const int64_t in_size = g.c * g.h * g.w;
    detail::parallel_for(inner, g.c, [&](int64_t c) { detail::im2col_1d(g, xn, in_size, 1, col, ld, c, c + 1); });
    return col;
  }
  detail::parallel_for(inner, g.c,
                       [&](int64_t c) { detail::im2col(g, xn, col, ld, c, c + 1, p0, p1); });
  return col;
}

// y (N, cout, cols) for a convolution with column geometry g and weight (cout, g.rows()).
void conv_forward(const ColGeom& g, int64_t N, int64_t cout, const float* x, const float* weight,
                  const float* bias, float* y) {
  const int64_t cols = g.cols(), rows = g.rows(), in_size = g.c * g.h * g.w;
  Plan p = make_plan(N, cols, rows, 2.0 * cout * rows * cols);
  const bool padded = uses_padded_rows_forward(g, cout);
  // The bias order of the path an image took before the padded image covered its shape: the
  // im2col path starts the sums with it for an image alone in its group (untiled or tiled),
  // the grouped path adds it after.
  const int64_t bg_im2col = p.bg;
  const bool padded_before = uses_padded_rows(g, cout);
  const auto bias_in_product = [&](int64_t b) {
    return !padded_before && std::min(bg_im2col, N - b / bg_im2col * bg_im2col) == 1;
  };
  if (padded && p.bg > 1) {  // one image per product: the padded image is per image
    p.bg = 1;
    p.groups = N;
    p.tile = cols;
    p.parallel_groups = p.nt > 1 && (N % p.nt == 0 || N >= 4 * p.nt);
  }
  auto group = [&](int64_t gi, int inner) {
    const int64_t b0 = gi * p.bg, nb = std::min(p.bg, N - b0), ld = nb * cols;
    if (nb == 1) {
      float* yn = y + b0 * cout * cols;
      if (padded) {
        conv_forward_padded(g, cout, x + b0 * in_size, weight, bias, bias_in_product(b0), yn,
                            inner);
        return;
      }
      if (bias)
        detail::parallel_for(inner, cout, [&](int64_t co) {
          std::fill(yn + co * cols, yn + (co + 1) * cols, bias[co]);
        });
      for (int64_t p0 = 0; p0 < cols; p0 += p.tile) {
        const int64_t p1 = std::min(cols, p0 + p.tile);
        int64_t ldc;
        const float* col = column_tile(g, x + b0 * in_size, p0, p1, inner, ldc);
        gemm_nt(inner, false, false, cout, p1 - p0, rows, weight, rows, col, ldc,
                bias ? 1.0f : 0.0f, yn + p0, cols);
      }
      return;
    }
    const float* col = columns(g, x, b0, nb, inner);
    float* tmp = workspace(Slot::kTemp, static_cast<std::size_t>(cout * ld));
    gemm_nt(inner, false, false, cout, ld, rows, weight, rows, col, ld, 0.0f, tmp, ld);
    detail::parallel_for(inner, cout, [&](int64_t co) {
      const float bv = bias ? bias[co] : 0.0f;
      for (int64_t b = 0; b < nb; ++b) {
        const float* s = tmp + co * ld + b * cols;
        float* d = y + ((b0 + b) * cout + co) * cols;
        for (int64_t i = 0; i < cols; ++i) d[i] = s[i] + bv;
      }
    });
  };
  if (p.parallel_groups) {
    // Groups write disjoint outputs, each computed the same way on any thread: dynamic
    // scheduling keeps the result bitwise fixed and lets a thread that keeps its core take over
    // groups from one that lost it (the 2 cores here are shared).
    const int64_t groups = p.groups;
#pragma omp parallel for num_threads(p.nt) schedule(dynamic, 1)
    for (int64_t gi = 0; gi < groups; ++gi) group(gi, 1);
  } else {
    for (int64_t gi = 0; gi < p.groups; ++gi) group(gi, p.nt);
  }
}

// whole_batch: when the whole batch has at most kWholeBatchCols output columns (ResNet-18's
// layer4: 8 x 63), run it as one group with im2col and gemm parallel inside: the weight
// gradient is then one gemm with K = N*cols and no per-thread partial sums to reduce.
constexpr int64_t kWholeBatchCols = 1024;
// Budget for per-group weight-gradient parts (floats, 16 MiB); larger (many groups of big
// weights: U-Net conv1d) falls back to per-thread parts.
constexpr int64_t kGroupPartialFloats = int64_t(4) << 20;

// dbias[co] = the sum over images n (in double, in n order) of the float sum of dy[n, co, :]
// (in position order). Each float sum is a chain of dependent adds, 4 cycles apiece; kLanes
// channels' chains are interleaved so that they overlap, each keeping its own order.
void bias_grad(int64_t N, int64_t cout, int64_t cols, const float* dy, float* dbias, int nt) {
  constexpr int64_t kLanes = 8;
  detail::parallel_for(nt, (cout + kLanes - 1) / kLanes, [&](int64_t blk) {
    const int64_t co0 = blk * kLanes, lanes = std::min(kLanes, cout - co0);
    double acc[kLanes] = {};
    for (int64_t n = 0; n < N; ++n) {
      const float* d = dy + (n * cout + co0) * cols;
      if (lanes < kLanes) {
        for (int64_t l = 0; l < lanes; ++l) {
          float s = 0.0f;
          for (int64_t i = 0; i < cols; ++i) s += d[l * cols + i];
          acc[l] += s;
        }
        continue;
      }
      float s0 = 0.0f, s1 = 0.0f, s2 = 0.0f, s3 = 0.0f, s4 = 0.0f, s5 = 0.0f, s6 = 0.0f, s7 = 0.0f;
      for (int64_t i = 0; i < cols; ++i) {
        s0 += d[i];
        s1 += d[cols + i];
        s2 += d[2 * cols + i];
        s3 += d[3 * cols + i];
        s4 += d[4 * cols + i];
        s5 += d[5 * cols + i];
        s6 += d[6 * cols + i];
        s7 += d[7 * cols + i];
      }
      acc[0] += s0;
      acc[1] += s1;
      acc[2] += s2;
      acc[3] += s3;
      acc[4] += s4;
      acc[5] += s5;
      acc[6] += s6;
      acc[7] += s7;
    }
    for (int64_t l = 0; l < lanes; ++l) dbias[co0 + l] = static_cast<float>(acc[l]);
  });
}

void conv_backward(const ColGeom& g, int64_t N, int64_t cout, const float* x, const float* weight,
                   const float* dy, float* dx, float* dweight, float* dbias,
                   bool whole_batch = false) {
  const int64_t cols = g.cols(), rows = g.rows(), in_size = g.c * g.h * g.w;
  Plan p = make_plan(N, cols, rows, 4.0 * cout * rows * cols);
  if (whole_batch && p.nt > 1 && N > 1 && N * cols <= kWholeBatchCols) {
    p.bg = N;
    p.groups = 1;
    p.tile = cols;
    p.parallel_groups = false;
  }
  if (dbias) bias_grad(N, cout, cols, dy, dbias, p.nt);
  if (!dx && !dweight) return;
  auto group = [&](int64_t gi, float* dw_part, bool first, int inner) {
    const int64_t b0 = gi * p.bg, nb = std::min(p.bg, N - b0), ld = nb * cols;
    if (nb == 1) {
      const float* xn = x + b0 * in_size;
      const float* dyn = dy + b0 * cout * cols;
      float* dxn = dx ? dx + b0 * in_size : nullptr;
      if (dxn && !g.identity())
        detail::parallel_for(inner, g.c, [&](int64_t c) {
          std::fill(dxn + c * g.h * g.w, dxn + (c + 1) * g.h * g.w, 0.0f);
        });
      const bool padded = dweight && uses_padded_rows(g, cout);
      if (padded) conv_weight_grad_padded(g, cout, xn, dyn, first ? 0.0f : 1.0f, dw_part, inner);
      for (int64_t p0 = 0; p0 < cols; p0 += p.tile) {
        const int64_t p1 = std::min(cols, p0 + p.tile), pc = p1 - p0;
        if (dweight && !padded) {
          int64_t ldc;
          const float* col = column_tile(g, xn, p0, p1, inner, ldc);
          gemm_nt(inner, false, true, cout, rows, pc, dyn + p0, cols, col, ldc,
                  first && p0 == 0 ? 0.0f : 1.0f, dw_part, rows);
        }
        if (!dxn) continue;
        if (g.identity()) {
          gemm_nt(inner, true, false, rows, pc, cout, weight, rows, dyn + p0, cols, 0.0f,
                  dxn + p0, cols);
          continue;
        }
        float* dcol = workspace(Slot::kGrad, static_cast<std::size_t>(rows * pc));
        gemm_nt(inner, true, false, rows, pc, cout, weight, rows, dyn + p0, cols, 0.0f, dcol, pc);
        detail::parallel_for(inner, g.c, [&](int64_t c) {
          detail::col2im_add(g, dcol, pc, dxn, c, c + 1, p0, p1);
        });
      }
      return;
    }
    // Several whole images: gather dy of the group into (cout, nb*cols).
    float* dyg = workspace(Slot::kTemp, static_cast<std::size_t>(cout * ld));
    detail::parallel_for(inner, cout, [&](int64_t co) {
      for (int64_t b = 0; b < nb; ++b)
        std::memcpy(dyg + co * ld + b * cols, dy + ((b0 + b) * cout + co) * cols,
                    sizeof(float) * cols);
    });
    if (dweight) {
      const float* col = columns(g, x, b0, nb, inner);
      gemm_nt(inner, false, true, cout, rows, ld, dyg, ld, col, ld, first ? 0.0f : 1.0f, dw_part,
              rows);
    }
    if (dx) {
      float* dcol = workspace(Slot::kGrad, static_cast<std::size_t>(rows * ld));
      gemm_nt(inner, true, false, rows, ld, cout, weight, rows, dyg, ld, 0.0f, dcol, ld);
      for (int64_t b = 0; b < nb; ++b) {
        float* dxb = dx + (b0 + b) * in_size;
        detail::parallel_for(inner, g.c, [&](int64_t c) {
          std::fill(dxb + c * g.h * g.w, dxb + (c + 1) * g.h * g.w, 0.0f);
          detail::col2im_add(g, dcol + b * cols, ld, dxb, c, c + 1);
        });
      }
    }
  };
  const int64_t wsize = cout * rows;
  if (p.parallel_groups && (!dweight || (p.groups - 1) * wsize <= kGroupPartialFloats)) {
    // One weight-gradient part per group (group 0's is dweight itself), added in group order
    // afterwards: groups can be scheduled dynamically (a thread that keeps its core takes
    // over groups from one that lost it) and the result is still bitwise fixed.
    float* parts = dweight ? workspace(Slot::kPartial, (p.groups - 1) * wsize) : nullptr;
    const int64_t groups = p.groups;
#pragma omp parallel num_threads(p.nt)
    {
#pragma omp for schedule(dynamic, 1)
      for (int64_t gi = 0; gi < groups; ++gi)
        group(gi, !dweight ? nullptr : gi == 0 ? dweight : parts + (gi - 1) * wsize, true, 1);
      if (dweight) {
        constexpr int64_t kChunk = 4096;  // floats of dweight per reduction chunk (stays in L1)
#pragma omp for schedule(static)
        for (int64_t e0 = 0; e0 < wsize; e0 += kChunk) {
          const int64_t e1 = std::min(wsize, e0 + kChunk);
          for (int64_t gi = 1; gi < groups; ++gi) {
            const float* src = parts + (gi - 1) * wsize;
#pragma omp simd
            for (int64_t e = e0; e < e1; ++e) dweight[e] += src[e];
          }
        }
      }
    }
  } else if (p.parallel_groups) {
    detail::parallel_sum(p.nt, p.groups, dweight, wsize,
                         [&](int64_t gi, float* part, bool first) { group(gi, part, first, 1); });
  } else {
    for (int64_t gi = 0; gi < p.groups; ++gi) group(gi, dweight, gi == 0, p.nt);
  }
}

// Column geometry of a transposed convolution seen from its output: im2col of y (Cout,1,OL)
// with the forward-convolution parameters has L columns, one per input position.
ColGeom transpose_geom(const ConvTranspose1dShape& s) {
  return {s.c_out, 1, s.out_l(), 1, s.k, 1, s.stride, 0, s.pad, 1, s.dil, 1, s.l};
}

// For stride 1 the data gradient is itself a convolution: dx = conv(dy, w') with w' the
// weight with in/out channels swapped and taps flipped, padding dil*(k-1) - pad. Running it
// through the forward path (cache tiles, batched gemm with K = Cout*KH*KW) avoids the col2im
// scatter and the short-K gemm (K = Cout) of the im2col data gradient.
bool dx_as_conv(const Conv2dShape& s) {
  return s.stride_h == 1 && s.stride_w == 1 && s.pad_h <= s.dil_h * (s.kh - 1) &&
         s.pad_w <= s.dil_w * (s.kw - 1);
}

std::atomic<ConvAlgorithm> g_conv_algorithm{ConvAlgorithm::kWinograd4x4};

// The Winograd tile a stride-1 3x3 convolution of shape ws takes now: 4 (F(4x4, 3x3)), 2
// (F(2x2, 3x3)) or 0 (the GEMM products). kWinograd4x4 takes F(2x2) where the 4 x 4 tiles do
// not fit but the 2 x 2 ones do.
int winograd_tile(const detail::WinogradShape& ws) {
  if (matmul_precision() != MatmulPrecision::kHighest) return 0;
  switch (conv_algorithm()) {
    case ConvAlgorithm::kWinograd4x4:
      if (detail::winograd_4x4_fits(ws)) return 4;
      return detail::winograd_fits(ws) ? 2 : 0;
    case ConvAlgorithm::kWinograd2x2:
      return detail::winograd_fits(ws) ? 2 : 0;
    case ConvAlgorithm::kGemm:
      break;
  }
  return 0;
}

bool plain_3x3(const Conv2dShape& s) {
  return s.kh == 3 && s.kw == 3 && s.stride_h == 1 && s.stride_w == 1 && s.dil_h == 1 && s.dil_w == 1;
}

detail::WinogradShape forward_winograd_shape(const Conv2dShape& s) {
  return {s.n, s.c_in, s.h, s.w, s.c_out, s.pad_h, s.pad_w};
}

// The data gradient as a convolution of dy (dx_as_conv): padding 2 - pad, channels swapped.
detail::WinogradShape data_grad_winograd_shape(const Conv2dShape& s) {
  return {s.n, s.c_out, s.out_h(), s.out_w(), s.c_in, 2 - s.pad_h, 2 - s.pad_w};
}

}  // namespace

void set_conv_algorithm(ConvAlgorithm algorithm) { g_conv_algorithm.store(algorithm, std::memory_order_relaxed); }

ConvAlgorithm conv_algorithm() { return g_conv_algorithm.load(std::memory_order_relaxed); }

ConvAlgorithm parse_conv_algorithm(const std::string& text) {
  if (text == "winograd-4x4") return ConvAlgorithm::kWinograd4x4;
  // "winograd": the name session 28's builds (F(2x2) alone) wrote into checkpoints and run.json
  if (text == "winograd-2x2" || text == "winograd") return ConvAlgorithm::kWinograd2x2;
  if (text == "gemm") return ConvAlgorithm::kGemm;
  throw Error("unknown convolution algorithm '" + text + "' (expected winograd-4x4, winograd-2x2 or gemm)");
}

const char* to_string(ConvAlgorithm algorithm) {
  switch (algorithm) {
    case ConvAlgorithm::kWinograd4x4:
      return "winograd-4x4";
    case ConvAlgorithm::kWinograd2x2:
      return "winograd-2x2";
    case ConvAlgorithm::kGemm:
      break;
  }
  return "gemm";
}

int conv2d_winograd_tile(const Conv2dShape& s) { return plain_3x3(s) ? winograd_tile(forward_winograd_shape(s)) : 0; }

bool conv2d_uses_winograd(const Conv2dShape& s) { return conv2d_winograd_tile(s) != 0; }

int conv2d_weight_grad_winograd_tile(const Conv2dShape& s) {
  // (winograd_4x4_fits already asks for the columns F(4x4)'s weight gradient needs)
  const int tile = conv2d_winograd_tile(s);
  return tile == 2 && !detail::winograd_weight_grad_pays(forward_winograd_shape(s)) ? 0 : tile;
}

bool conv2d_weight_grad_uses_winograd(const Conv2dShape& s) { return conv2d_weight_grad_winograd_tile(s) != 0; }

int conv2d_data_grad_winograd_tile(const Conv2dShape& s) {
  return plain_3x3(s) && dx_as_conv(s) ? winograd_tile(data_grad_winograd_shape(s)) : 0;
}

bool conv2d_data_grad_uses_winograd(const Conv2dShape& s) { return conv2d_data_grad_winograd_tile(s) != 0; }

namespace {

void winograd_forward(int tile, const detail::WinogradShape& ws, const float* x, const float* weight,
                      const float* bias, float* y) {
  if (tile == 4)
    detail::conv3x3_winograd_4x4(ws, x, weight, bias, y);
  else
    detail::conv3x3_winograd(ws, x, weight, bias, y);
}

}  // namespace

void conv2d_forward(const Conv2dShape& s, const float* x, const float* weight, const float* bias,
                    float* y) {
  check_shape(s, "conv2d_forward");
  if (const int tile = conv2d_winograd_tile(s)) {
    winograd_forward(tile, forward_winograd_shape(s), x, weight, bias, y);
    return;
  }
  conv_forward(geom(s), s.n, s.c_out, x, weight, bias, y);
}

void conv2d_data_grad_as_conv(const Conv2dShape& s, const float* weight, const float* dy,
                              float* dx) {
  const int64_t K = s.kh * s.kw;
  float* wt = workspace(Slot::kWeight, static_cast<std::size_t>(s.c_in * s.c_out * K));
  // In the weight's own order (co, then ci): the reads are one sequential stream, and the writes
  // of one co go to c_in short runs (one cache line each for K <= 16), which the next co
  // continues, so they stay in L1 (c_in = 512: 32 KiB). (Blocks of 16 input channels across all
  // co read the weight 16 * K floats at a time, c_in * K apart, and waited on memory: 3 % of a
  // quick training step.)
  constexpr int64_t kBlock = 16;  // output channels per task
  const int64_t blocks = (s.c_out + kBlock - 1) / kBlock;
  const int nt = detail::threads_for(double(s.c_in) * s.c_out * K, 1.0e5);
  detail::parallel_for(nt, blocks, [&](int64_t bi) {
    const int64_t co0 = bi * kBlock, co1 = std::min(s.c_out, co0 + kBlock);
    for (int64_t co = co0; co < co1; ++co)
      for (int64_t ci = 0; ci < s.c_in; ++ci) {
        const float* src = weight + (co * s.c_in + ci) * K;
        float* dst = wt + (ci * s.c_out + co) * K;
        for (int64_t t = 0; t < K; ++t) dst[t] = src[K - 1 - t];
      }
  });
  if (const int tile = conv2d_data_grad_winograd_tile(s)) {
    winograd_forward(tile, data_grad_winograd_shape(s), dy, wt, nullptr, dx);
    return;
  }
  const ColGeom g{s.c_out,   s.out_h(), s.out_w(), s.kh,     s.kw,
                  1,         1,         s.dil_h * (s.kh - 1) - s.pad_h,
                  s.dil_w * (s.kw - 1) - s.pad_w,
                  s.dil_h,   s.dil_w,   s.h,       s.w};
  conv_forward(g, s.n, s.c_in, dy, wt, nullptr, dx);
}

void conv2d_backward(const Conv2dShape& s, const float* x, const float* weight, const float* dy,
                     float* dx, float* dweight, float* dbias) {
  check_shape(s, "conv2d_backward");
  const int dw_tile = dweight ? conv2d_weight_grad_winograd_tile(s) : 0;
  if (dw_tile != 0) {
    const detail::WinogradShape ws = forward_winograd_shape(s);
    if (dw_tile == 4)
      detail::conv3x3_winograd_4x4_weight_grad(ws, x, dy, dweight);
    else
      detail::conv3x3_winograd_weight_grad(ws, x, dy, dweight);
    const int64_t cols = s.out_h() * s.out_w();
    if (dbias) bias_grad(s.n, s.c_out, cols, dy, dbias, detail::threads_for(double(s.n) * s.c_out * cols, 1.0e6));
    if (dx) conv2d_data_grad_as_conv(s, weight, dy, dx);  // 3x3, stride 1, pad <= 2: dx_as_conv
    return;
  }
  if (dx && dx_as_conv(s) && !(s.kh == 1 && s.kw == 1)) {
    conv_backward(geom(s), s.n, s.c_out, x, weight, dy, nullptr, dweight, dbias, true);
    conv2d_data_grad_as_conv(s, weight, dy, dx);
    return;
  }
  conv_backward(geom(s), s.n, s.c_out, x, weight, dy, dx, dweight, dbias, true);
}

void conv1d_forward(const Conv1dShape& s, const float* x, const float* weight, const float* bias,
                    float* y) {
  check_shape(s, "conv1d_forward");
  conv_forward(geom(as_2d(s)), s.n, s.c_out, x, weight, bias, y);
}

void conv1d_backward(const Conv1dShape& s, const float* x, const float* weight, const float* dy,
                     float* dx, float* dweight, float* dbias) {
  check_shape(s, "conv1d_backward");
  const Conv2dShape s2 = as_2d(s);
  if (dx && dx_as_conv(s2) && s.k > 1) {
    conv_backward(geom(s2), s.n, s.c_out, x, weight, dy, nullptr, dweight, dbias);
    conv2d_data_grad_as_conv(s2, weight, dy, dx);
    return;
  }
  conv_backward(geom(s2), s.n, s.c_out, x, weight, dy, dx, dweight, dbias);
}

// Transposed convolution = the data-gradient of a convolution: per group of images,
// col (Cout*K, nb*L) = weight^T x_group, then col2im onto each y_n (plus bias). Images are
// grouped as in conv_forward (U-Net upsampling layers have L = 4..16 positions per sample).
namespace {

// x of images [b0, b0+nb) as one (C, nb*L) matrix (x itself when nb == 1).
const float* gather_rows(const float* x, int64_t C, int64_t L, int64_t b0, int64_t nb, int inner,
                         Slot slot) {
  if (nb == 1) return x + b0 * C * L;
  float* t = workspace(slot, static_cast<std::size_t>(C * nb * L));
  detail::parallel_for(inner, C, [&](int64_t c) {
    for (int64_t b = 0; b < nb; ++b)
      std::memcpy(t + c * nb * L + b * L, x + ((b0 + b) * C + c) * L, sizeof(float) * L);
  });
  return t;
}

}  // namespace

void conv_transpose1d_forward(const ConvTranspose1dShape& s, const float* x, const float* weight,
                              const float* bias, float* y) {
  check_shape(s, "conv_transpose1d_forward");
  const ColGeom g = transpose_geom(s);
  const int64_t rows = g.rows(), OL = s.out_l();
  const Plan p = make_plan(s.n, s.l, s.c_in, 2.0 * rows * s.c_in * s.l);
  auto group = [&](int64_t gi, int inner) {
    const int64_t b0 = gi * p.bg, nb = std::min(p.bg, s.n - b0), ld = nb * s.l;
    const float* xg = gather_rows(x, s.c_in, s.l, b0, nb, inner, Slot::kTemp);
    float* col = workspace(Slot::kCol, static_cast<std::size_t>(rows * ld));
    gemm_nt(inner, true, false, rows, ld, s.c_in, weight, rows, xg, ld, 0.0f, col, ld);
    for (int64_t b = 0; b < nb; ++b) {
      float* yn = y + (b0 + b) * s.c_out * OL;
      detail::parallel_for(inner, s.c_out, [&](int64_t co) {
        std::fill(yn + co * OL, yn + (co + 1) * OL, bias ? bias[co] : 0.0f);
        detail::col2im_add(g, col + b * s.l, ld, yn, co, co + 1);
      });
    }
  };
  if (p.parallel_groups) detail::parallel_for(p.nt, p.groups, [&](int64_t gi) { group(gi, 1); });
  else for (int64_t gi = 0; gi < p.groups; ++gi) group(gi, p.nt);
}

void conv_transpose1d_backward(const ConvTranspose1dShape& s, const float* x,
                               const float* weight, const float* dy, float* dx, float* dweight,
                               float* dbias) {
  check_shape(s, "conv_transpose1d_backward");
  const ColGeom g = transpose_geom(s);
  const int64_t rows = g.rows(), OL = s.out_l();
  const Plan p = make_plan(s.n, s.l, s.c_in, 4.0 * rows * s.c_in * s.l);
  if (dbias) {
    detail::parallel_for(p.nt, s.c_out, [&](int64_t co) {
      double acc = 0.0;
      for (int64_t n = 0; n < s.n; ++n)
        for (int64_t i = 0; i < OL; ++i) acc += dy[(n * s.c_out + co) * OL + i];
      dbias[co] = static_cast<float>(acc);
    });
  }
  if (!dx && !dweight) return;
  auto group = [&](int64_t gi, float* dw_part, bool first, int inner) {
    const int64_t b0 = gi * p.bg, nb = std::min(p.bg, s.n - b0), ld = nb * s.l;
    float* col = workspace(Slot::kCol, static_cast<std::size_t>(rows * ld));
    for (int64_t b = 0; b < nb; ++b) {
      const float* dyn = dy + (b0 + b) * s.c_out * OL;
      detail::parallel_for(inner, s.c_out,
                           [&](int64_t co) { detail::im2col(g, dyn, col + b * s.l, ld, co, co + 1); });
    }
    if (dx) {
      if (nb == 1) {
        gemm_nt(inner, false, false, s.c_in, s.l, rows, weight, rows, col, ld, 0.0f,
                dx + b0 * s.c_in * s.l, s.l);
      } else {
        float* dxg = workspace(Slot::kGrad, static_cast<std::size_t>(s.c_in * ld));
        gemm_nt(inner, false, false, s.c_in, ld, rows, weight, rows, col, ld, 0.0f, dxg, ld);
        detail::parallel_for(inner, s.c_in, [&](int64_t c) {
          for (int64_t b = 0; b < nb; ++b)
            std::memcpy(dx + ((b0 + b) * s.c_in + c) * s.l, dxg + c * ld + b * s.l,
                        sizeof(float) * s.l);
        });
      }
    }
    if (dweight) {
      const float* xg = gather_rows(x, s.c_in, s.l, b0, nb, inner, Slot::kTemp);
      gemm_nt(inner, false, true, s.c_in, rows, ld, xg, ld, col, ld, first ? 0.0f : 1.0f, dw_part,
              rows);
    }
  };
  if (p.parallel_groups) {
    detail::parallel_sum(p.nt, p.groups, dweight, s.c_in * rows,
                         [&](int64_t gi, float* part, bool first) { group(gi, part, first, 1); });
  } else {
    for (int64_t gi = 0; gi < p.groups; ++gi) group(gi, dweight, gi == 0, p.nt);
  }
}

}  // namespace ipress::kernels
