// conv2d / conv1d / conv_transpose1d fast kernels against their naive twins on odd shapes
// (stride, padding, dilation, non-square, batch 1 and 3, 1x1), with and without bias and with
// gradients skipped; and 1 thread against 2 threads.
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"
#include "ipress/kernels/naive.h"

#include "ipress/base/error.h"
#include "unit/kernels_test_util.h"

namespace ipress::kernels {
namespace {
using test::all_close;
using test::random_vec;

// float32 im2col+gemm vs double-accumulating loops: rtol 1e-4 plus 1e-4 of the largest value.
constexpr double kRtol = 1e-4, kAtolRel = 1e-4;

Conv2dShape shape2d(int64_t n, int64_t ci, int64_t h, int64_t w, int64_t co, int64_t kh,
                    int64_t kw, int64_t sh, int64_t sw, int64_t ph, int64_t pw, int64_t dh,
                    int64_t dw) {
  Conv2dShape s{n, ci, h, w, co, kh, kw};
  s.stride_h = sh;
  s.stride_w = sw;
  s.pad_h = ph;
  s.pad_w = pw;
  s.dil_h = dh;
  s.dil_w = dw;
  return s;
}

using test::Conv2dResult;
using test::run2d;

void expect_close(const Conv2dResult& a, const Conv2dResult& b, const std::string& what) {
  EXPECT_TRUE(all_close(a.y, b.y, kRtol, kAtolRel)) << what << " y";
  EXPECT_TRUE(all_close(a.dx, b.dx, kRtol, kAtolRel)) << what << " dx";
  EXPECT_TRUE(all_close(a.dw, b.dw, kRtol, kAtolRel)) << what << " dweight";
  EXPECT_TRUE(all_close(a.db, b.db, kRtol, kAtolRel)) << what << " dbias";
}

const Conv2dShape kShapes[] = {
    shape2d(1, 3, 11, 13, 5, 3, 3, 1, 1, 1, 1, 1, 1),  // 3x3 same padding
    shape2d(3, 4, 12, 9, 6, 3, 2, 2, 1, 1, 0, 1, 1),   // stride 2x1, non-square kernel
    shape2d(3, 2, 15, 14, 3, 3, 3, 1, 2, 2, 1, 2, 3),  // dilation, asymmetric stride/pad
    shape2d(3, 2, 15, 14, 3, 3, 3, 1, 1, 2, 1, 2, 3),  // dilation, stride 1 (dx as a conv)
    shape2d(2, 5, 8, 10, 7, 1, 1, 1, 1, 0, 0, 1, 1),   // 1x1 (gemm on the input directly)
    shape2d(3, 6, 9, 7, 4, 1, 1, 2, 2, 0, 0, 1, 1),    // 1x1 stride 2 (ResNet downsample)
    shape2d(1, 3, 21, 17, 4, 7, 7, 2, 2, 3, 3, 1, 1),  // ResNet stem 7x7/2 pad 3
    shape2d(3, 2, 5, 4, 3, 5, 4, 1, 1, 2, 1, 1, 1),    // kernel as large as the padded input
    // large images are split into column tiles that do not start at row boundaries:
    shape2d(1, 4, 80, 81, 3, 3, 3, 1, 1, 1, 1, 1, 1),   // 6480 columns -> 2 tiles of 3240
    shape2d(3, 114, 20, 21, 2, 3, 3, 1, 1, 1, 1, 1, 1), // 1026 rows -> 256-column tiles
    shape2d(1, 40, 61, 99, 2, 3, 3, 2, 2, 1, 1, 1, 1),  // stride 2, 31x50 columns, 3 tiles
    shape2d(1, 1100, 20, 20, 2, 1, 1, 1, 1, 0, 0, 1, 1), // 1x1 tiled: gemm on input slices
    // stride 1 with output width == input width (im2col's shifted whole-plane copy):
    shape2d(2, 3, 9, 11, 4, 5, 5, 1, 1, 4, 4, 2, 2),    // dilated same padding
    shape2d(2, 3, 7, 6, 2, 3, 1, 1, 1, 2, 0, 1, 1),     // 3x1, taller output (pad > (k-1)/2)
    shape2d(3, 4, 1, 5, 3, 3, 3, 1, 1, 1, 1, 1, 1),     // one row: most taps fall in padding
    shape2d(1, 2, 2, 1, 3, 3, 3, 1, 1, 2, 1, 1, 1),     // one column, pad beyond the image
    shape2d(1, 40, 90, 37, 2, 3, 5, 1, 1, 1, 2, 1, 1),  // 600 rows: tiles that start mid-row
    // stride 2 along rows (im2col's vector even-element copy): 16 outputs (one full vector, the
    // last read is the row's last element), 33 = 2 vectors + 1, and a 1x1 with no padding
    shape2d(2, 3, 7, 31, 2, 1, 1, 1, 2, 0, 0, 1, 1),
    shape2d(1, 2, 6, 66, 3, 3, 3, 2, 2, 1, 1, 1, 1),
    shape2d(2, 3, 5, 31, 2, 3, 3, 1, 2, 0, 0, 1, 1),
    // stride 1 and outputs >= 32 wide (products read the column matrix from a padded copy of
    // the image): no padding, dilation with asymmetric padding, an even non-square kernel
    shape2d(2, 3, 9, 40, 4, 3, 3, 1, 1, 0, 0, 1, 1),
    shape2d(3, 2, 12, 45, 3, 3, 3, 1, 1, 2, 3, 2, 2),
    shape2d(1, 5, 6, 33, 2, 2, 4, 1, 1, 1, 2, 1, 1),
};

TEST(KernelsConv2d, MatchesNaive) {
  uint64_t seed = 100;
  for (const auto& s : kShapes)
    for (bool bias : {true, false}) {
      const auto fast = run2d(s, false, bias, seed);
      const auto ref = run2d(s, true, bias, seed);
      expect_close(fast, ref, "shape #" + std::to_string(&s - kShapes) + " bias " +
                                  std::to_string(bias));
      seed += 10;
    }
}

// At kMedium every product of a convolution (the padded-image forward and weight gradient, the
// data gradient) takes bfloat16-rounded inputs: the naive convolution on rounded x, w and dy is
// the reference within float32 summation, and the unrounded one is not. The bias gradient is a
// float32 sum of dy, not a product, and is left out.
TEST(KernelsConv2d, MediumPrecisionRoundsEveryProductsInputs) {
  if (!bf16_matmul_available()) GTEST_SKIP() << "no AVX512_BF16";
  const MatmulPrecisionScope medium(MatmulPrecision::kMedium);
  const Conv2dShape shapes[] = {
      shape2d(2, 3, 9, 40, 4, 3, 3, 1, 1, 0, 0, 1, 1),    // padded-image path
      shape2d(3, 2, 12, 45, 3, 3, 3, 1, 1, 2, 3, 2, 2),   // same, dilated, asymmetric padding
      shape2d(2, 8, 10, 36, 16, 3, 3, 1, 1, 1, 1, 1, 1),  // ResNet-like 3x3 same padding
      shape2d(3, 4, 12, 9, 6, 3, 2, 2, 1, 1, 0, 1, 1),    // im2col path (stride 2)
  };
  uint64_t seed = 700;
  for (const auto& s : shapes) {
    const std::string what = "shape #" + std::to_string(&s - shapes);
    const int64_t OH = s.out_h(), OW = s.out_w();
    const auto x = random_vec(s.n * s.c_in * s.h * s.w, seed);
    const auto w = random_vec(s.c_out * s.c_in * s.kh * s.kw, seed + 1);
    const auto dy = random_vec(s.n * s.c_out * OH * OW, seed + 2);
    std::vector<float> y(dy.size()), dx(x.size()), dw(w.size());
    conv2d_forward(s, x.data(), w.data(), nullptr, y.data());
    conv2d_backward(s, x.data(), w.data(), dy.data(), dx.data(), dw.data(), nullptr);
    const auto xr = test::rounded(x), wr = test::rounded(w), dyr = test::rounded(dy);
    std::vector<float> y_ref(y.size()), dx_ref(dx.size()), dw_ref(dw.size());
    conv2d_forward_naive(s, xr.data(), wr.data(), nullptr, y_ref.data());
    conv2d_backward_naive(s, xr.data(), wr.data(), dyr.data(), dx_ref.data(), dw_ref.data(), nullptr);
    EXPECT_TRUE(all_close(y, y_ref, kRtol, kAtolRel)) << what << " y";
    EXPECT_TRUE(all_close(dx, dx_ref, kRtol, kAtolRel)) << what << " dx";
    EXPECT_TRUE(all_close(dw, dw_ref, kRtol, kAtolRel)) << what << " dweight";
    std::vector<float> y32(y.size());
    conv2d_forward_naive(s, x.data(), w.data(), nullptr, y32.data());
    EXPECT_FALSE(all_close(y, y32, kRtol, kAtolRel)) << what << ": the forward was not rounded";
    seed += 10;
  }
}

// Deep-layer shapes (ResNet-18 layer4-like: few columns per image, > 8e6 FLOP) on 2 threads: the
// backward runs the whole batch as one group with the gemms parallel inside (no per-thread
// partial weight gradients). Checked against the naive twin, and bitwise on a repeat.
TEST(KernelsConv2d, WholeBatchBackwardOnTwoThreads) {
  const Conv2dShape shapes[] = {
      shape2d(4, 64, 5, 6, 64, 3, 3, 1, 1, 1, 1, 1, 1),   // 3x3: weight gradient, dx as a conv
      shape2d(4, 64, 10, 12, 64, 3, 3, 2, 2, 1, 1, 1, 1), // 3x3/2: dx through col2im
      shape2d(8, 96, 10, 12, 128, 1, 1, 2, 2, 0, 0, 1, 1), // 1x1/2 downsample
  };
  uint64_t seed = 500;
  for (const auto& s : shapes) {
    Conv2dResult fast, again;
    test::with_threads(2, [&] {
      fast = run2d(s, false, true, seed);
      again = run2d(s, false, true, seed);
    });
    const Conv2dResult ref = run2d(s, true, true, seed);
    expect_close(fast, ref, "whole-batch shape #" + std::to_string(&s - shapes));
    EXPECT_TRUE(test::bitwise_equal(fast.dw, again.dw));
    EXPECT_TRUE(test::bitwise_equal(fast.dx, again.dx));
    seed += 10;
  }
}

TEST(KernelsConv2d, SkippedGradientsAndBadShapes) {
  const auto s = shape2d(3, 4, 10, 9, 5, 3, 3, 2, 2, 1, 1, 1, 1);
  const auto x = random_vec(s.n * s.c_in * s.h * s.w, 1), w = random_vec(5 * 4 * 9, 2);
  const auto dy = random_vec(s.n * 5 * s.out_h() * s.out_w(), 3);
  std::vector<float> dw(w.size()), dw_ref(w.size()), dx(x.size()), dx_ref(x.size());
  conv2d_backward(s, x.data(), w.data(), dy.data(), nullptr, dw.data(), nullptr);
  conv2d_backward(s, x.data(), w.data(), dy.data(), dx.data(), nullptr, nullptr);
  conv2d_backward_naive(s, x.data(), w.data(), dy.data(), dx_ref.data(), dw_ref.data(), nullptr);
  EXPECT_TRUE(all_close(dw, dw_ref, kRtol, kAtolRel));
  EXPECT_TRUE(all_close(dx, dx_ref, kRtol, kAtolRel));
  auto bad = s;
  bad.kh = 30;  // larger than the padded input: empty output
  EXPECT_THROW(conv2d_forward(bad, x.data(), w.data(), nullptr, dx.data()), Error);
  bad = s;
  bad.stride_w = 0;
  EXPECT_THROW(conv2d_backward(bad, x.data(), w.data(), dy.data(), dx.data(), nullptr, nullptr),
               Error);
}

// Shapes big enough (> 8e6 FLOP, twice the per-thread minimum) that the 2-thread run really splits work: batch 4 takes the
// "threads own whole image groups" path, batch 1 and 3 the "parallel inside each gemm" path.
// Forward and data gradients agree to rounding (the image grouping, hence gemm sizes, depends on
// the thread count); a repeated run at the same thread count is bitwise identical.
TEST(KernelsConv2d, OneThreadEqualsTwoThreads) {
  for (int64_t n : {1, 3, 4}) {
    const auto s = shape2d(n, 32, 24, 26, 32, 3, 3, 1, 1, 1, 1, 1, 1);
    Conv2dResult one, two, two_again;
    test::with_threads(1, [&] { one = run2d(s, false, true, 7); });
    test::with_threads(2, [&] {
      two = run2d(s, false, true, 7);
      two_again = run2d(s, false, true, 7);
    });
    expect_close(two, one, "batch " + std::to_string(n) + " 2 vs 1 threads");
    EXPECT_TRUE(test::bitwise_equal(two.y, two_again.y));
    EXPECT_TRUE(test::bitwise_equal(two.dx, two_again.dx));
    EXPECT_TRUE(test::bitwise_equal(two.dw, two_again.dw));
    EXPECT_TRUE(test::bitwise_equal(two.db, two_again.db));
  }
}

// Output channel co of a convolution is the same k-ordered sum over weight row co and the
// column matrix however many channels there are; products with few rows (here 40 output
// channels) read the column matrix (or the padded image's rows) in place, products with many
// (120) pack it. So the first 40 channels of a 120-channel forward equal the 40-channel forward
// bit for bit, on the padded-image path (stride 1, 40 wide), the im2col path (stride 2) and a
// 1-D convolution, with and without bias, on 1 and 2 threads.
TEST(KernelsConv2d, FewOutputChannelsGiveTheBitsOfMany) {
  const Conv2dShape shapes[] = {shape2d(2, 6, 10, 40, 120, 3, 3, 1, 1, 1, 1, 1, 1),
                                shape2d(3, 5, 17, 23, 120, 3, 3, 2, 2, 1, 1, 1, 1),
                                shape2d(4, 48, 1, 16, 120, 1, 5, 1, 1, 0, 2, 1, 1)};
  constexpr int64_t kFew = 40;
  uint64_t seed = 300;
  for (int nt : {1, 2})
    for (const Conv2dShape& many : shapes)
      for (bool with_bias : {false, true}) {
        Conv2dShape few = many;
        few.c_out = kFew;
        const int64_t plane = many.out_h() * many.out_w(), taps = many.c_in * many.kh * many.kw;
        const auto x = random_vec(many.n * many.c_in * many.h * many.w, seed++);
        const auto w = random_vec(many.c_out * taps, seed++);  // few's weight: its first rows
        const auto b = random_vec(many.c_out, seed++);
        std::vector<float> y_many(many.n * many.c_out * plane), y_few(few.n * kFew * plane);
        test::with_threads(nt, [&] {
          conv2d_forward(many, x.data(), w.data(), with_bias ? b.data() : nullptr, y_many.data());
          conv2d_forward(few, x.data(), w.data(), with_bias ? b.data() : nullptr, y_few.data());
        });
        for (int64_t n = 0; n < many.n; ++n) {
          const std::vector<float> head(y_many.begin() + n * many.c_out * plane,
                                        y_many.begin() + (n * many.c_out + kFew) * plane);
          const std::vector<float> part(y_few.begin() + n * kFew * plane,
                                        y_few.begin() + (n + 1) * kFew * plane);
          EXPECT_TRUE(test::bitwise_equal(head, part))
              << "image " << n << " of " << many.n << "x" << many.c_in << "x" << many.h << "x"
              << many.w << " stride " << many.stride_w << ", bias " << with_bias << ", threads "
              << nt;
        }
      }
}

// The forward is the product of the weight and the column matrix, whichever way it reads the
// column matrix (im2col's copy, the padded image, its stride-s phase planes): built here by
// its definition (row (c, ky, kx), column (oy, ox), zero outside the image) and multiplied with
// kernels::gemm, it gives conv2d_forward's bits. Shapes: stride 1 narrow and wide, strides 2
// and 3 with 3x3, 5x5 and 7x7 kernels, dilation, a shape too narrow for the padded image;
// 40 and 120 output channels; both matmul precisions; 1 and 2 threads. With a bias the sums
// either start from it (C filled, beta = 1) or get it added after; when K fits one block the
// two agree, so a bias is checked for K <= 256, and for larger K the forward must equal one
// of the two.
// (The GEMM path's property: ConvAlgorithm::kGemm; Winograd, which the two 32- and 16-channel
// stride-1 shapes would take, has its own tests in kernels_winograd_test.cpp.)
TEST(KernelsConv2d, ForwardIsTheProductOfItsColumnMatrix) {
  const ConvAlgorithmScope gemm_path(ConvAlgorithm::kGemm);
  const Conv2dShape shapes[] = {
      shape2d(2, 7, 18, 24, 40, 3, 3, 1, 1, 1, 1, 1, 1),   // stride 1, 24 wide (K 63)
      shape2d(2, 32, 18, 24, 40, 3, 3, 1, 1, 1, 1, 1, 1),  // the same, K 288
      shape2d(1, 4, 12, 70, 40, 3, 3, 1, 1, 1, 1, 1, 1),   // stride 1, 70 wide
      shape2d(2, 6, 36, 48, 40, 3, 3, 2, 2, 1, 1, 1, 1),   // stride 2
      shape2d(2, 3, 72, 96, 40, 5, 5, 2, 2, 2, 2, 1, 1),   // the small encoder's first layer
      shape2d(1, 3, 41, 75, 40, 7, 7, 2, 2, 3, 3, 1, 1),   // a ResNet stem, odd sizes
      shape2d(1, 5, 40, 92, 40, 3, 3, 3, 3, 1, 2, 1, 1),   // stride 3, asymmetric padding
      shape2d(1, 4, 40, 66, 40, 3, 3, 2, 2, 2, 2, 2, 2),   // stride 2, dilation 2
      shape2d(2, 16, 9, 9, 40, 3, 3, 1, 1, 1, 1, 1, 1),    // 9 wide: im2col
  };
  uint64_t seed = 700;
  for (MatmulPrecision precision : {MatmulPrecision::kHighest, MatmulPrecision::kMedium})
    for (int nt : {1, 2})
      for (Conv2dShape s : shapes)
        for (int64_t cout : {40, 120}) {
          s.c_out = cout;
          const MatmulPrecisionScope scope(precision);
          const int64_t OH = s.out_h(), OW = s.out_w(), cols = OH * OW;
          const int64_t rows = s.c_in * s.kh * s.kw;
          const auto x = random_vec(s.n * s.c_in * s.h * s.w, seed++);
          const auto w = random_vec(cout * rows, seed++);
          const auto b = random_vec(cout, seed++);
          std::vector<float> y(s.n * cout * cols), yb(y.size());
          test::with_threads(nt, [&] {
            conv2d_forward(s, x.data(), w.data(), nullptr, y.data());
            conv2d_forward(s, x.data(), w.data(), b.data(), yb.data());
          });
          std::vector<float> col(rows * cols), ref(cout * cols), ref_in(cout * cols);
          for (int64_t n = 0; n < s.n; ++n) {
            for (int64_t c = 0; c < s.c_in; ++c)
              for (int64_t ky = 0; ky < s.kh; ++ky)
                for (int64_t kx = 0; kx < s.kw; ++kx)
                  for (int64_t oy = 0; oy < OH; ++oy)
                    for (int64_t ox = 0; ox < OW; ++ox) {
                      const int64_t iy = oy * s.stride_h - s.pad_h + ky * s.dil_h;
                      const int64_t ix = ox * s.stride_w - s.pad_w + kx * s.dil_w;
                      const bool in = iy >= 0 && iy < s.h && ix >= 0 && ix < s.w;
                      col[((c * s.kh + ky) * s.kw + kx) * cols + oy * OW + ox] =
                          in ? x[((n * s.c_in + c) * s.h + iy) * s.w + ix] : 0.0f;
                    }
            for (int64_t co = 0; co < cout; ++co)
              std::fill(ref_in.begin() + co * cols, ref_in.begin() + (co + 1) * cols, b[co]);
            test::with_threads(1, [&] {
              gemm(false, false, cout, cols, rows, 1.0f, w.data(), rows, col.data(), cols, 0.0f,
                   ref.data(), cols);
              gemm(false, false, cout, cols, rows, 1.0f, w.data(), rows, col.data(), cols, 1.0f,
                   ref_in.data(), cols);
            });
            const std::string what = std::to_string(s.c_in) + "x" + std::to_string(s.h) + "x" +
                                     std::to_string(s.w) + " k" + std::to_string(s.kh) +
                                     " stride " + std::to_string(s.stride_w) + " cout " +
                                     std::to_string(cout) + " threads " + std::to_string(nt) +
                                     " " + to_string(precision) + " image " + std::to_string(n);
            const std::vector<float> got(y.begin() + n * cout * cols,
                                         y.begin() + (n + 1) * cout * cols);
            EXPECT_TRUE(test::bitwise_equal(got, ref)) << what;
            std::vector<float> ref_after(ref);
            for (int64_t co = 0; co < cout; ++co)
              for (int64_t p = 0; p < cols; ++p) ref_after[co * cols + p] += b[co];
            const std::vector<float> got_b(yb.begin() + n * cout * cols,
                                           yb.begin() + (n + 1) * cout * cols);
            if (rows <= 256) {
              EXPECT_TRUE(test::bitwise_equal(ref_in, ref_after)) << what;
              EXPECT_TRUE(test::bitwise_equal(got_b, ref_after)) << what << ", bias";
            } else {
              EXPECT_TRUE(test::bitwise_equal(got_b, ref_after) ||
                          test::bitwise_equal(got_b, ref_in))
                  << what << ", bias";
            }
          }
        }
}

TEST(KernelsConv1d, MatchesNaive) {
  struct C1 {
    int64_t n, ci, l, co, k, stride, pad, dil;
  };
  const C1 cases[] = {{1, 3, 17, 4, 5, 1, 2, 1}, {3, 4, 16, 5, 3, 2, 1, 1},
                      {3, 2, 19, 3, 3, 1, 2, 2}, {2, 6, 9, 4, 1, 1, 0, 1},
                      {3, 8, 40, 16, 5, 1, 2, 1},
                      // same-length 1-D geometries: the U-Net's batch shapes, one position,
                      // dilation over 33 positions, taps wider than the sequence
                      {32, 64, 16, 128, 5, 1, 2, 1}, {4, 16, 4, 32, 5, 1, 2, 1},
                      {2, 5, 1, 3, 3, 1, 1, 1},     {2, 3, 33, 4, 5, 1, 4, 2},
                      {1, 2, 6, 3, 7, 1, 3, 1}};
  uint64_t seed = 300;
  for (const auto& c : cases) {
    Conv1dShape s{c.n, c.ci, c.l, c.co, c.k, c.stride, c.pad, c.dil};
    const int64_t OL = s.out_l();
    const auto x = random_vec(s.n * s.c_in * s.l, seed), w = random_vec(s.c_out * s.c_in * s.k, seed + 1);
    const auto b = random_vec(s.c_out, seed + 2), dy = random_vec(s.n * s.c_out * OL, seed + 3);
    std::vector<float> y(s.n * s.c_out * OL), y_ref(y.size()), dx(x.size(), 9.0f),
        dx_ref(x.size()), dw(w.size(), 9.0f), dw_ref(w.size()), db(b.size(), 9.0f),
        db_ref(b.size());
    conv1d_forward(s, x.data(), w.data(), b.data(), y.data());
    conv1d_forward_naive(s, x.data(), w.data(), b.data(), y_ref.data());
    conv1d_backward(s, x.data(), w.data(), dy.data(), dx.data(), dw.data(), db.data());
    conv1d_backward_naive(s, x.data(), w.data(), dy.data(), dx_ref.data(), dw_ref.data(),
                          db_ref.data());
    EXPECT_TRUE(all_close(y, y_ref, kRtol, kAtolRel));
    EXPECT_TRUE(all_close(dx, dx_ref, kRtol, kAtolRel));
    EXPECT_TRUE(all_close(dw, dw_ref, kRtol, kAtolRel));
    EXPECT_TRUE(all_close(db, db_ref, kRtol, kAtolRel));
    seed += 10;
  }
}

// Stride-1 1-D convolutions (the U-Net's) build their column matrix for a whole group of images
// with masked 16-float copies. The same convolution as a 2-D one along the height, input
// (N, C, L, 1) with a (k, 1) kernel, has the same column matrix (row c*k + i, column = position)
// through the per-image im2col, and the same grouping of images, so it must give the same bits:
// forward, both gradients (dx as a convolution of dy), the bias gradient; the weight gradient at
// 1 thread only (on 2 threads conv2d sums a small batch's weight gradient in one product, its
// `whole_batch` rule, where conv1d splits it by groups of images). Lengths 1-33 (under,
// at and over one 16-float vector, several of them), taps wider than the sequence, valid and
// over-padded outputs, dilation, 1-32 images, 1 and 2 threads.
TEST(KernelsConv1d, MaskedColumnsGiveTheBitsOfTheTwoDimensionalPath) {
  struct C1 {
    int64_t n, ci, l, co, k, pad, dil;
  };
  const C1 cases[] = {{32, 64, 16, 64, 5, 2, 1},  {32, 128, 8, 128, 5, 2, 1},
                      {32, 256, 4, 256, 5, 2, 1}, {3, 5, 1, 4, 3, 1, 1},
                      {2, 3, 15, 4, 5, 2, 1},     {5, 4, 17, 6, 3, 1, 1},
                      {2, 3, 33, 4, 5, 4, 2},     {1, 2, 6, 3, 7, 3, 1},
                      {4, 3, 20, 5, 5, 0, 1},     {3, 2, 9, 3, 3, 4, 1},
                      {2, 4, 40, 3, 3, 1, 3}};
  uint64_t seed = 900;
  for (int nt : {1, 2})
    for (const auto& c : cases) {
      const Conv1dShape s{c.n, c.ci, c.l, c.co, c.k, 1, c.pad, c.dil};
      const Conv2dShape t = shape2d(c.n, c.ci, c.l, 1, c.co, c.k, 1, 1, 1, c.pad, 0, c.dil, 1);
      ASSERT_EQ(t.out_h(), s.out_l());
      const int64_t OL = s.out_l();
      const auto x = random_vec(s.n * s.c_in * s.l, seed++);
      const auto w = random_vec(s.c_out * s.c_in * s.k, seed++);
      const auto b = random_vec(s.c_out, seed++);
      const auto dy = random_vec(s.n * s.c_out * OL, seed++);
      Conv2dResult one, two;
      for (Conv2dResult* r : {&one, &two}) {
        r->y.assign(s.n * s.c_out * OL, 9.0f);
        r->dx.assign(x.size(), 9.0f);
        r->dw.assign(w.size(), 9.0f);
        r->db.assign(b.size(), 9.0f);
      }
      test::with_threads(nt, [&] {
        conv1d_forward(s, x.data(), w.data(), b.data(), one.y.data());
        conv1d_backward(s, x.data(), w.data(), dy.data(), one.dx.data(), one.dw.data(),
                        one.db.data());
        conv2d_forward(t, x.data(), w.data(), b.data(), two.y.data());
        conv2d_backward(t, x.data(), w.data(), dy.data(), two.dx.data(), two.dw.data(),
                        two.db.data());
      });
      const std::string what = "n " + std::to_string(c.n) + " c " + std::to_string(c.ci) +
                               " l " + std::to_string(c.l) + " k " + std::to_string(c.k) +
                               " pad " + std::to_string(c.pad) + " dil " + std::to_string(c.dil) +
                               " threads " + std::to_string(nt);
      EXPECT_TRUE(test::bitwise_equal(one.y, two.y)) << what << ": y";
      EXPECT_TRUE(test::bitwise_equal(one.dx, two.dx)) << what << ": dx";
      if (nt == 1) {
        EXPECT_TRUE(test::bitwise_equal(one.dw, two.dw)) << what << ": dw";
      }
      EXPECT_TRUE(test::bitwise_equal(one.db, two.db)) << what << ": db";
    }
}

// The bias gradient's order (conv.cpp's bias_grad): per image, the float sum of dy over the
// positions in order; over images, a double sum in image order. Computed here in that order, it
// must equal the kernel's bit for bit, for channel counts around its 8-channel interleave
// (1-19), 1 and 2 threads.
TEST(KernelsConv2d, BiasGradientIsTheOrderedSum) {
  uint64_t seed = 1200;
  for (int nt : {1, 2})
    for (int64_t cout : {1, 3, 7, 8, 9, 16, 19}) {
      const Conv2dShape s = shape2d(3, 2, 9, 13, cout, 3, 3, 2, 2, 1, 1, 1, 1);
      const int64_t cols = s.out_h() * s.out_w();
      const auto x = random_vec(s.n * s.c_in * s.h * s.w, seed++);
      const auto w = random_vec(cout * s.c_in * 9, seed++);
      const auto dy = random_vec(s.n * cout * cols, seed++);
      std::vector<float> db(cout, 9.0f), ref(cout);
      for (int64_t co = 0; co < cout; ++co) {
        double acc = 0.0;
        for (int64_t n = 0; n < s.n; ++n) {
          float sum = 0.0f;
          for (int64_t i = 0; i < cols; ++i) sum += dy[(n * cout + co) * cols + i];
          acc += sum;
        }
        ref[co] = static_cast<float>(acc);
      }
      test::with_threads(nt, [&] {
        conv2d_backward(s, x.data(), w.data(), dy.data(), nullptr, nullptr, db.data());
      });
      EXPECT_TRUE(test::bitwise_equal(db, ref)) << "cout " << cout << " threads " << nt;
    }
}

TEST(KernelsConvTranspose1d, MatchesNaive) {
  struct CT {
    int64_t n, ci, l, co, k, stride, pad, output_pad, dil;
  };
  const CT cases[] = {{1, 3, 8, 4, 4, 2, 1, 0, 1},  {3, 4, 7, 5, 3, 2, 1, 1, 1},
                      {3, 2, 9, 3, 3, 1, 2, 0, 2},  {2, 5, 6, 3, 1, 1, 0, 0, 1},
                      {3, 3, 5, 2, 3, 1, 0, 1, 2},  // output_pad < dil (allowed by PyTorch)
                      {4, 32, 16, 24, 4, 2, 1, 0, 1},
                      {9, 16, 4, 8, 4, 2, 1, 0, 1}};  // U-Net upsampling: many short images
  uint64_t seed = 500;
  for (const auto& c : cases) {
    ConvTranspose1dShape s{c.n, c.ci, c.l, c.co, c.k, c.stride, c.pad, c.output_pad, c.dil};
    const int64_t OL = s.out_l();
    const auto x = random_vec(s.n * s.c_in * s.l, seed), w = random_vec(s.c_in * s.c_out * s.k, seed + 1);
    const auto b = random_vec(s.c_out, seed + 2), dy = random_vec(s.n * s.c_out * OL, seed + 3);
    std::vector<float> y(s.n * s.c_out * OL), y_ref(y.size()), dx(x.size(), 9.0f),
        dx_ref(x.size()), dw(w.size(), 9.0f), dw_ref(w.size()), db(b.size(), 9.0f),
        db_ref(b.size());
    conv_transpose1d_forward(s, x.data(), w.data(), b.data(), y.data());
    conv_transpose1d_forward_naive(s, x.data(), w.data(), b.data(), y_ref.data());
    conv_transpose1d_backward(s, x.data(), w.data(), dy.data(), dx.data(), dw.data(), db.data());
    conv_transpose1d_backward_naive(s, x.data(), w.data(), dy.data(), dx_ref.data(),
                                    dw_ref.data(), db_ref.data());
    const std::string what = "case #" + std::to_string(&c - cases);
    EXPECT_TRUE(all_close(y, y_ref, kRtol, kAtolRel)) << what;
    EXPECT_TRUE(all_close(dx, dx_ref, kRtol, kAtolRel)) << what;
    EXPECT_TRUE(all_close(dw, dw_ref, kRtol, kAtolRel)) << what;
    EXPECT_TRUE(all_close(db, db_ref, kRtol, kAtolRel)) << what;
    seed += 10;
  }
  ConvTranspose1dShape bad{1, 2, 4, 2, 3, 2, 0, 2, 1};  // output_pad >= stride and >= dil
  std::vector<float> buf(64);
  EXPECT_THROW(conv_transpose1d_forward(bad, buf.data(), buf.data(), nullptr, buf.data()), Error);
}

TEST(KernelsConvTranspose1d, OneThreadEqualsTwoThreads) {
  ConvTranspose1dShape s{4, 64, 128, 64, 4, 2, 1, 0, 1};  // > 8e6 FLOP: really 2 threads
  const auto x = random_vec(s.n * s.c_in * s.l, 1), w = random_vec(s.c_in * s.c_out * s.k, 2);
  const auto dy = random_vec(s.n * s.c_out * s.out_l(), 3);
  std::vector<float> y1(s.n * s.c_out * s.out_l()), y2(y1.size()), dx1(x.size()), dx2(x.size()),
      dw1(w.size()), dw2(w.size());
  test::with_threads(1, [&] {
    conv_transpose1d_forward(s, x.data(), w.data(), nullptr, y1.data());
    conv_transpose1d_backward(s, x.data(), w.data(), dy.data(), dx1.data(), dw1.data(), nullptr);
  });
  test::with_threads(2, [&] {
    conv_transpose1d_forward(s, x.data(), w.data(), nullptr, y2.data());
    conv_transpose1d_backward(s, x.data(), w.data(), dy.data(), dx2.data(), dw2.data(), nullptr);
  });
  // Images are grouped per thread count (so gemm sizes differ): equal to rounding.
  EXPECT_TRUE(all_close(y2, y1, 1e-5, 1e-5));
  EXPECT_TRUE(all_close(dx2, dx1, 1e-5, 1e-5));
  EXPECT_TRUE(all_close(dw2, dw1, 1e-5, 1e-5));
  // The same thread count twice: bitwise identical.
  std::vector<float> y3(y2.size()), dw3(dw2.size());
  test::with_threads(2, [&] {
    conv_transpose1d_forward(s, x.data(), w.data(), nullptr, y3.data());
    conv_transpose1d_backward(s, x.data(), w.data(), dy.data(), nullptr, dw3.data(), nullptr);
  });
  EXPECT_TRUE(test::bitwise_equal(y2, y3));
  EXPECT_TRUE(test::bitwise_equal(dw2, dw3));
}

}  // namespace
}  // namespace ipress::kernels
