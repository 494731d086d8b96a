// Winograd F(2x2, 3x3) (kernels/conv.h, ConvAlgorithm::kWinograd) against the double-precision
// naive convolution: the forward, the weight gradient and the data gradient on odd shapes (every padding 0..2, odd
// outputs whose last tiles hang over the edge, batch 1 and 3, one block and many), its error
// against the GEMM path's error on the same inputs, 1 thread against 2, and which shapes take it.
#include <cmath>
#include <string>

#include "ipress/base/error.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"
#include "ipress/kernels/naive.h"
#include "unit/kernels_test_util.h"

namespace ipress::kernels {
namespace {
using test::random_vec;

Conv2dShape shape3x3(int64_t n, int64_t ci, int64_t h, int64_t w, int64_t co, int64_t ph, int64_t pw) {
  Conv2dShape s{n, ci, h, w, co, 3, 3};
  s.pad_h = ph;
  s.pad_w = pw;
  return s;
}

std::string name(const Conv2dShape& s) {
  return std::to_string(s.n) + "x" + std::to_string(s.c_in) + "x" + std::to_string(s.h) + "x" + std::to_string(s.w) +
         " -> " + std::to_string(s.c_out) + " pad " + std::to_string(s.pad_h) + "," + std::to_string(s.pad_w);
}

using Outputs = test::Conv2dResult;
using test::run2d;

// max |a - ref| over max |ref|
double relative_error(const std::vector<float>& a, const std::vector<float>& ref) {
  double worst = 0, scale = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    worst = std::max(worst, std::fabs(double(a[i]) - double(ref[i])));
    scale = std::max(scale, std::fabs(double(ref[i])));
  }
  return worst / scale;
}

const Conv2dShape kShapes[] = {
    shape3x3(2, 16, 13, 17, 20, 1, 1),   // same padding, odd output: last tiles half outside
    shape3x3(1, 32, 8, 8, 16, 0, 0),     // valid: 6 x 6
    shape3x3(3, 17, 8, 15, 18, 2, 2),    // pad 2: 10 x 17
    shape3x3(2, 24, 10, 14, 16, 1, 0),   // pads differ per axis
    shape3x3(1, 16, 4, 8, 16, 0, 0),     // one tile row: 2 x 6
    shape3x3(8, 16, 20, 30, 24, 1, 1),   // many blocks (they run in parallel on 2 threads)
    shape3x3(1, 64, 14, 18, 64, 1, 1),   // a ResNet-18 layer shape at batch 1
    shape3x3(8, 17, 13, 17, 20, 1, 1),   // batches with tile columns enough for the weight gradient
    shape3x3(12, 16, 8, 15, 18, 2, 2),
};

TEST(KernelsWinograd, TheseShapesTakeIt) {
  for (const Conv2dShape& s : kShapes) {
    EXPECT_TRUE(conv2d_uses_winograd(s)) << name(s);
    EXPECT_TRUE(conv2d_data_grad_uses_winograd(s)) << name(s);
    EXPECT_EQ(conv2d_weight_grad_uses_winograd(s), s.n >= 8) << name(s);  // 140-420 columns below
  }
}

TEST(KernelsWinograd, MatchesNaiveForwardAndGradients) {
  for (const Conv2dShape& s : kShapes)
    for (bool bias : {true, false}) {
      const Outputs ref = run2d(s, true, bias, 11);
      const Outputs got = run2d(s, false, bias, 11);
      EXPECT_TRUE(test::all_close(got.y, ref.y, 1e-4, 1e-5)) << name(s) << " y, bias " << bias;
      EXPECT_TRUE(test::all_close(got.dx, ref.dx, 1e-4, 1e-5)) << name(s) << " dx";
      EXPECT_TRUE(test::all_close(got.dw, ref.dw, 1e-4, 1e-5)) << name(s) << " dweight";
      EXPECT_TRUE(test::all_close(got.db, ref.db, 1e-5, 1e-6)) << name(s) << " dbias";
    }
}

// The transforms' sums and differences add rounding: Winograd's error is a few times the direct
// products' (both against the double-precision sums), never orders of magnitude more.
TEST(KernelsWinograd, ErrorStaysNearTheDirectProducts) {
  for (const Conv2dShape& s : {kShapes[0], kShapes[5], kShapes[6], kShapes[7]}) {
    const Outputs ref = run2d(s, true, true, 5);
    const Outputs wino = run2d(s, false, true, 5);
    Outputs direct;
    {
      const ConvAlgorithmScope gemm(ConvAlgorithm::kGemm);
      EXPECT_FALSE(conv2d_uses_winograd(s));
      direct = run2d(s, false, true, 5);
    }
    const double ew = relative_error(wino.y, ref.y), ed = relative_error(direct.y, ref.y);
    const double ewx = relative_error(wino.dx, ref.dx), edx = relative_error(direct.dx, ref.dx);
    const double eww = relative_error(wino.dw, ref.dw), edw = relative_error(direct.dw, ref.dw);
    EXPECT_LT(ew, 2e-6) << name(s);
    EXPECT_LT(ewx, 2e-6) << name(s);
    EXPECT_LT(eww, 2e-6) << name(s);
    EXPECT_LT(ew, 8 * ed + 1e-7) << name(s) << ": winograd " << ew << ", gemm " << ed;
    EXPECT_LT(ewx, 8 * edx + 1e-7) << name(s) << ": winograd " << ewx << ", gemm " << edx;
    EXPECT_LT(eww, 8 * edw + 1e-7) << name(s) << ": winograd " << eww << ", gemm " << edw;
    EXPECT_FALSE(test::bitwise_equal(wino.y, direct.y)) << name(s) << ": the switch changed nothing";
  }
}

// The forward and the data gradient split their blocks over the threads; the weight gradient sums
// them per thread, so it is fixed for a thread count and equal to 1 thread's up to rounding.
TEST(KernelsWinograd, OneThreadGivesTheBitsOfTwo) {
  for (const Conv2dShape& s : {kShapes[5], kShapes[6], kShapes[2], kShapes[8]}) {
    Outputs one, two, again;
    test::with_threads(1, [&] { one = run2d(s, false, true, 3); });
    test::with_threads(2, [&] {
      two = run2d(s, false, true, 3);
      again = run2d(s, false, true, 3);
    });
    EXPECT_TRUE(test::bitwise_equal(one.y, two.y)) << name(s);
    EXPECT_TRUE(test::bitwise_equal(one.dx, two.dx)) << name(s);
    EXPECT_TRUE(test::bitwise_equal(one.db, two.db)) << name(s);
    EXPECT_TRUE(test::bitwise_equal(again.dw, two.dw)) << name(s);
    EXPECT_TRUE(test::all_close(two.dw, one.dw, 1e-5, 1e-6)) << name(s);
  }
}

TEST(KernelsWinograd, OtherShapesPrecisionsAndTheSwitchKeepTheProducts) {
  Conv2dShape strided = kShapes[0];
  strided.stride_h = strided.stride_w = 2;
  Conv2dShape dilated = kShapes[0];
  dilated.dil_h = dilated.dil_w = 2;
  Conv2dShape five = kShapes[0];
  five.kh = five.kw = 5;
  Conv2dShape padded3 = kShapes[0];
  padded3.pad_h = 3;
  const Conv2dShape few_in = shape3x3(2, 8, 9, 11, 20, 1, 1), few_out = shape3x3(2, 20, 9, 11, 8, 1, 1);
  const Conv2dShape one_row = shape3x3(1, 16, 3, 9, 16, 0, 0);  // output 1 x 7
  // narrow outputs, where the tiles over the edges and the junk columns eat the gain: 9 x 11
  // (0.63 of the direct multiplications), ResNet-18's layer4 (7 x 9: 0.68)
  const Conv2dShape narrow = shape3x3(2, 16, 9, 11, 20, 1, 1), layer4 = shape3x3(8, 512, 7, 9, 512, 1, 1);
  for (const Conv2dShape& s : {strided, dilated, five, padded3, few_in, few_out, one_row, narrow, layer4}) {
    EXPECT_FALSE(conv2d_uses_winograd(s)) << name(s) << " k " << s.kh << " stride " << s.stride_h;
    EXPECT_FALSE(conv2d_weight_grad_uses_winograd(s)) << name(s);
  }
  EXPECT_FALSE(conv2d_data_grad_uses_winograd(strided));
  {
    const MatmulPrecisionScope medium(MatmulPrecision::kMedium);
    EXPECT_FALSE(conv2d_uses_winograd(kShapes[0]));
    EXPECT_FALSE(conv2d_data_grad_uses_winograd(kShapes[0]));
  }
  EXPECT_EQ(parse_conv_algorithm("gemm"), ConvAlgorithm::kGemm);
  EXPECT_EQ(parse_conv_algorithm("winograd"), ConvAlgorithm::kWinograd);
  EXPECT_STREQ(to_string(ConvAlgorithm::kGemm), "gemm");
  EXPECT_THROW(parse_conv_algorithm("fft"), Error);
  EXPECT_EQ(conv_algorithm(), ConvAlgorithm::kWinograd);  // the default
}

}  // namespace
}  // namespace ipress::kernels
