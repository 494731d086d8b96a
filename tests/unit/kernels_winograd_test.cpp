// Winograd F(4x4, 3x3) and F(2x2, 3x3) (kernels/conv.h, ConvAlgorithm::kWinograd4x4 and
// kWinograd2x2) against the double-precision naive convolution: the forward, the weight gradient and
// the data gradient on odd shapes (every padding 0..2, odd outputs whose last tiles hang over the
// edge, one block and many), their error against the GEMM path's error on the same inputs, 1 thread
// against 2, and which shapes take which.
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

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

// F(2x2): too few tile columns for F(4x4) (< 512), so the default takes F(2x2) on them too.
const std::vector<Conv2dShape> kShapes2 = {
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

// F(4x4): batches of at least 512 tile columns (ceil(oh / 4) x (ceil(ow / 4) + 1) per image).
const std::vector<Conv2dShape> kShapes4 = {
    shape3x3(24, 16, 13, 17, 20, 1, 1),  // odd output 13 x 17: the last tiles hang 3 over each edge
    shape3x3(32, 32, 18, 18, 16, 0, 0),  // valid: 16 x 16
    shape3x3(32, 17, 12, 20, 18, 2, 2),  // pad 2: 14 x 22 (its data gradient: 12 x 20, 576 columns)
    shape3x3(28, 24, 14, 18, 16, 1, 0),  // pads differ per axis: 14 x 16
    shape3x3(8, 16, 40, 60, 24, 1, 1),   // many blocks
    shape3x3(8, 32, 28, 36, 32, 1, 1),   // a ResNet-18 layer1 shape, half the width
    shape3x3(2, 16, 8, 600, 16, 1, 1),   // rows over 512 wide: the phase split's steps off the stack
};

// One Winograd form: the algorithm that selects it, its tile, its shapes, and the largest error
// (over the output's scale, against the double-precision sums) it may have, absolutely and as a
// multiple of the products' error on the same inputs. F(4x4)'s transforms have coefficients up
// to 8 (and G's 1/6, 1/24), so it rounds about ten times more than the products; F(2x2)'s
// coefficients are 1 and 1/2.
struct Form {
  const char* name;
  ConvAlgorithm algorithm;
  int tile;
  const std::vector<Conv2dShape>* shapes;
  double max_error, max_vs_gemm;
};

const Form kForms[] = {
    {"F(2x2)", ConvAlgorithm::kWinograd2x2, 2, &kShapes2, 2e-6, 8},
#if defined(__AVX512F__)  // (F(4x4) is built for AVX-512 only; elsewhere the default takes F(2x2))
    {"F(4x4)", ConvAlgorithm::kWinograd4x4, 4, &kShapes4, 1.5e-5, 40},
#endif
};

TEST(KernelsWinograd, TheseShapesTakeIt) {
  for (const Form& f : kForms) {
    const ConvAlgorithmScope algorithm(f.algorithm);
    for (const Conv2dShape& s : *f.shapes) {
      EXPECT_EQ(conv2d_winograd_tile(s), f.tile) << f.name << " " << name(s);
      EXPECT_EQ(conv2d_data_grad_winograd_tile(s), f.tile) << f.name << " " << name(s);
      // F(2x2): 140-420 columns below for n >= 8; F(4x4) asks for its columns in the forward
      EXPECT_EQ(conv2d_weight_grad_winograd_tile(s), f.tile == 4 || s.n >= 8 ? f.tile : 0) << f.name << " " << name(s);
    }
  }
  // the default takes F(2x2) where the batch is too small for F(4x4), and F(4x4) on narrow outputs
  // F(2x2) leaves to the products when the batch is large: the Diffusion Policy step's layer3 (128
  // frames of 7 x 9: 0.51 of the direct multiplications) but not its layer4 (4 x 5: 0.6, 384 columns)
  for (const Conv2dShape& s : kShapes2) EXPECT_EQ(conv2d_winograd_tile(s), 2) << name(s);
#if defined(__AVX512F__)
  EXPECT_EQ(conv2d_winograd_tile(shape3x3(128, 256, 7, 9, 256, 1, 1)), 4);
#endif
  EXPECT_EQ(conv2d_winograd_tile(shape3x3(128, 512, 4, 5, 512, 1, 1)), 0);
}

TEST(KernelsWinograd, MatchesNaiveForwardAndGradients) {
  for (const Form& f : kForms) {
    const ConvAlgorithmScope algorithm(f.algorithm);
    for (const Conv2dShape& s : *f.shapes)
      for (bool bias : {true, false}) {
        const Outputs ref = run2d(s, true, bias, 11);
        const Outputs got = run2d(s, false, bias, 11);
        EXPECT_TRUE(test::all_close(got.y, ref.y, 1e-4, 1e-4)) << f.name << " " << name(s) << " y, bias " << bias;
        EXPECT_TRUE(test::all_close(got.dx, ref.dx, 1e-4, 1e-4)) << f.name << " " << name(s) << " dx";
        EXPECT_TRUE(test::all_close(got.dw, ref.dw, 1e-4, 1e-4)) << f.name << " " << name(s) << " dweight";
        EXPECT_TRUE(test::all_close(got.db, ref.db, 1e-5, 1e-6)) << f.name << " " << name(s) << " dbias";
      }
  }
}

// The transforms' sums and differences add rounding: each form's error is bounded absolutely and
// as a multiple of the direct products' (both against the double-precision sums).
TEST(KernelsWinograd, ErrorStaysNearTheDirectProducts) {
  for (const Form& f : kForms) {
    const std::vector<Conv2dShape>& shapes = *f.shapes;
    const std::vector<Conv2dShape> some =
        f.tile == 2 ? std::vector<Conv2dShape>{shapes[0], shapes[5], shapes[6], shapes[7]} : shapes;
    for (const Conv2dShape& s : some) {
      const Outputs ref = run2d(s, true, true, 5);
      Outputs wino, direct;
      {
        const ConvAlgorithmScope algorithm(f.algorithm);
        wino = run2d(s, false, true, 5);
      }
      {
        const ConvAlgorithmScope gemm(ConvAlgorithm::kGemm);
        EXPECT_FALSE(conv2d_uses_winograd(s));
        direct = run2d(s, false, true, 5);
      }
      const double ew = relative_error(wino.y, ref.y), ed = relative_error(direct.y, ref.y);
      const double ewx = relative_error(wino.dx, ref.dx), edx = relative_error(direct.dx, ref.dx);
      const double eww = relative_error(wino.dw, ref.dw), edw = relative_error(direct.dw, ref.dw);
      const std::string at = std::string(f.name) + " " + name(s);
      EXPECT_LT(ew, f.max_error) << at;
      EXPECT_LT(ewx, f.max_error) << at;
      EXPECT_LT(eww, f.max_error) << at;
      EXPECT_LT(ew, f.max_vs_gemm * ed + 1e-7) << at << ": winograd " << ew << ", gemm " << ed;
      EXPECT_LT(ewx, f.max_vs_gemm * edx + 1e-7) << at << ": winograd " << ewx << ", gemm " << edx;
      EXPECT_LT(eww, f.max_vs_gemm * edw + 1e-7) << at << ": winograd " << eww << ", gemm " << edw;
      EXPECT_FALSE(test::bitwise_equal(wino.y, direct.y)) << at << ": the switch changed nothing";
      std::printf("%s: y %.2e (gemm %.2e), dx %.2e (%.2e), dweight %.2e (%.2e)\n", at.c_str(), ew, ed, ewx, edx, eww,
                  edw);
    }
  }
}

// The forward and the data gradient split their blocks over the threads; the weight gradient sums
// them per thread, so it is fixed for a thread count and equal to 1 thread's up to rounding.
TEST(KernelsWinograd, OneThreadGivesTheBitsOfTwo) {
  for (const Form& f : kForms) {
    const ConvAlgorithmScope algorithm(f.algorithm);
    const std::vector<Conv2dShape>& shapes = *f.shapes;
    const std::vector<Conv2dShape> some =
        f.tile == 2 ? std::vector<Conv2dShape>{shapes[5], shapes[6], shapes[2], shapes[8]}
                    : std::vector<Conv2dShape>{shapes[0], shapes[2], shapes[4]};
    for (const Conv2dShape& s : some) {
      Outputs one, two, again;
      test::with_threads(1, [&] { one = run2d(s, false, true, 3); });
      test::with_threads(2, [&] {
        two = run2d(s, false, true, 3);
        again = run2d(s, false, true, 3);
      });
      EXPECT_TRUE(test::bitwise_equal(one.y, two.y)) << f.name << " " << name(s);
      EXPECT_TRUE(test::bitwise_equal(one.dx, two.dx)) << f.name << " " << name(s);
      EXPECT_TRUE(test::bitwise_equal(one.db, two.db)) << f.name << " " << name(s);
      EXPECT_TRUE(test::bitwise_equal(again.dw, two.dw)) << f.name << " " << name(s);
      EXPECT_TRUE(test::all_close(two.dw, one.dw, 1e-5, f.max_error)) << f.name << " " << name(s);
    }
  }
}

TEST(KernelsWinograd, OtherShapesPrecisionsAndTheSwitchKeepTheProducts) {
  Conv2dShape strided = kShapes2[0];
  strided.stride_h = strided.stride_w = 2;
  Conv2dShape dilated = kShapes2[0];
  dilated.dil_h = dilated.dil_w = 2;
  Conv2dShape five = kShapes2[0];
  five.kh = five.kw = 5;
  Conv2dShape padded3 = kShapes2[0];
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
    EXPECT_FALSE(conv2d_uses_winograd(kShapes2[0]));
    EXPECT_FALSE(conv2d_data_grad_uses_winograd(kShapes2[0]));
  }
  EXPECT_EQ(parse_conv_algorithm("gemm"), ConvAlgorithm::kGemm);
  EXPECT_EQ(parse_conv_algorithm("winograd-4x4"), ConvAlgorithm::kWinograd4x4);
  EXPECT_EQ(parse_conv_algorithm("winograd-2x2"), ConvAlgorithm::kWinograd2x2);
  EXPECT_EQ(parse_conv_algorithm("winograd"), ConvAlgorithm::kWinograd2x2);  // session 28's files
  for (ConvAlgorithm a : {ConvAlgorithm::kWinograd4x4, ConvAlgorithm::kWinograd2x2, ConvAlgorithm::kGemm})
    EXPECT_EQ(parse_conv_algorithm(to_string(a)), a);
  EXPECT_THROW(parse_conv_algorithm("fft"), Error);
  EXPECT_EQ(conv_algorithm(), ConvAlgorithm::kWinograd4x4);  // the default
}

}  // namespace
}  // namespace ipress::kernels
