#pragma once
// Winograd F(2x2, 3x3) (winograd.cpp) and F(4x4, 3x3) (winograd_4x4.cpp, at the end) for stride-1
// 3x3 convolutions (private to libipress/src/kernels; the public switch is kernels::conv_algorithm()
// in ipress/kernels/conv.h; both run through winograd_driver.h). F(2x2): each 2x2 output tile
// comes from a 4x4 input tile: V = B^T d B per input channel, U = G g G^T per filter, M = sum over
// channels of U .* V (16 products, one per tile position xi, as matrix products (K, C) x (C, tiles)),
// Y = A^T M A. That is 16 multiplications per tile and channel pair instead of 36. The weight
// gradient runs the same way backwards (dU = sum of (A dY A^T) .* V, dweight = G^T dU G); the
// data gradient is the forward of the flipped filters (kernels/conv.cpp).
#include <algorithm>
#include <cstdint>

namespace ipress::kernels::detail {

// x (n, c, h, w) -> y (n, k, oh, ow) with oh = h + 2 pad_h - 2, ow = w + 2 pad_w - 2.
struct WinogradShape {
  int64_t n, c, h, w, k, pad_h, pad_w;
  int64_t out_h() const { return h + 2 * pad_h - 2; }
  int64_t out_w() const { return w + 2 * pad_w - 2; }
};

/// The output tiles by tile rows ((image, tile row) pairs, tw tiles and one junk column each), in
/// blocks of whole tile rows.
struct WinogradBlocks {
  int64_t th, tw;     // tile rows per image, tiles per tile row
  int64_t rows;       // tile rows in all: n * th
  int64_t per_block;  // tile rows per block
  int64_t count;      // blocks
};

/// Blocks of `tile` x `tile` output tiles whose transformed inputs and products ((tile + 2)^2 x
/// (c + k) floats per column) fill about budget_floats, but at least min_tiles columns.
inline WinogradBlocks plan_winograd_blocks(const WinogradShape& s, int64_t tile, int64_t budget_floats,
                                           int64_t min_tiles) {
  WinogradBlocks b;
  b.th = (s.out_h() + tile - 1) / tile;
  b.tw = (s.out_w() + tile - 1) / tile;
  b.rows = s.n * b.th;
  const int64_t per_column = (tile + 2) * (tile + 2) * (s.c + s.k);
  const int64_t tiles = std::max(min_tiles, budget_floats / per_column);
  b.per_block = std::max<int64_t>(1, std::min(b.rows, tiles / (b.tw + 1)));
  b.count = (b.rows + b.per_block - 1) / b.per_block;
  return b;
}

/// The condition both forms share: pads 0..2, an output of at least 2 x 2, >= 16 channels in and
/// out, and `tile` x `tile` tiles needing at most max_ratio of the direct products' 9
/// multiplications per output ((tile + 2)^2 per tile column, the junk column of each tile row
/// and the tiles hanging over odd edges included).
inline bool winograd_tiles_pay(const WinogradShape& s, int64_t tile, double max_ratio) {
  if (!(s.pad_h >= 0 && s.pad_h <= 2 && s.pad_w >= 0 && s.pad_w <= 2 && s.out_h() >= 2 && s.out_w() >= 2 &&
        s.c >= 16 && s.k >= 16))
    return false;
  const int64_t th = (s.out_h() + tile - 1) / tile, tw = (s.out_w() + tile - 1) / tile;
  return double((tile + 2) * (tile + 2)) * double(th * (tw + 1)) <= max_ratio * 9.0 * double(s.out_h() * s.out_w());
}

/// True when the shape is one Winograd takes (pads 0..2, an output of at least 2 x 2, and
/// channel counts where its products are worth the transforms).
bool winograd_fits(const WinogradShape& s);

/// y = conv(x, weight) + bias; weight (k, c, 3, 3), bias (k) or nullptr. Precondition:
/// winograd_fits(s). The tiles are split into blocks that depend on the shape alone, and each
/// output is computed the same way on any thread: the result does not depend on the thread count.
void conv3x3_winograd(const WinogradShape& s, const float* x, const float* weight, const float* bias,
                      float* y);

/// dweight (k, c, 3, 3) of the same convolution for the output gradient dy (n, k, oh, ow): per
/// tile position xi, dU[xi] (k, c) = sum over tiles of (A dY A^T)[xi] x V[xi], then G^T dU G.
/// Blocks are summed in a fixed order for a given thread count (equal to other thread counts up
/// to float rounding, as the GEMM weight gradients). Precondition: winograd_fits(s).
void conv3x3_winograd_weight_grad(const WinogradShape& s, const float* x, const float* dy, float* dweight);
/// True when the weight gradient has tiles enough for Winograd to pay (a batch, not one image).
bool winograd_weight_grad_pays(const WinogradShape& s);

/// Winograd F(4x4, 3x3) (winograd_4x4.cpp; AVX-512 builds): 6x6 input tiles for 4x4 output tiles,
/// 36 multiplications per tile and channel pair instead of 144. The same contracts as the F(2x2)
/// functions above; winograd_4x4_fits also asks for a batch of at least 512 tile columns, which
/// covers the weight gradient too.
bool winograd_4x4_fits(const WinogradShape& s);
void conv3x3_winograd_4x4(const WinogradShape& s, const float* x, const float* weight, const float* bias,
                          float* y);
void conv3x3_winograd_4x4_weight_grad(const WinogradShape& s, const float* x, const float* dy, float* dweight);

}  // namespace ipress::kernels::detail
