// Convolution and pooling ops: values against direct loops, gradients on odd shapes with
// stride/padding/dilation, errors.
#include <gtest/gtest.h>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/core/ops.h"
#include "support/gradcheck.h"

using namespace ipress;
using ipress::testing::GradcheckOptions;
using ipress::testing::gradcheck;
using V = std::vector<Tensor>;

namespace {
Tensor rnd(const Shape& s, uint64_t seed) {
  Generator g(seed);
  return uniform(s, -1.f, 1.f, g);
}
// Distinct values 0.01 apart in random order: no near-ties for max (finite differences would
// straddle the kink), spacing > 2h.
Tensor distinct(const Shape& s, uint64_t seed) {
  Generator g(seed);
  const int64_t n = s.numel();
  std::vector<float> v(n);
  for (int64_t i = 0; i < n; ++i) v[i] = 0.01f * (i - n / 2);
  for (int64_t i = n - 1; i > 0; --i) std::swap(v[i], v[g.uniform_int(i + 1)]);
  return from_vector(v, s);
}
}  // namespace

TEST(OpsConv, Conv2dMatchesDirectLoop) {
  Tensor x = rnd({2, 3, 7, 6}, 1), w = rnd({4, 3, 3, 2}, 2), b = rnd({4}, 3);
  const Int2 st{2, 1}, pad{1, 2}, dil{2, 1};
  Tensor y = conv2d(x, w, b, st, pad, dil);
  const int64_t OH = (7 + 2 - 2 * 2 - 1) / 2 + 1, OW = (6 + 4 - 1 - 1) / 1 + 1;
  ASSERT_EQ(y.shape(), (Shape{2, 4, OH, OW}));
  for (int n = 0; n < 2; ++n)
    for (int co = 0; co < 4; ++co)
      for (int oh = 0; oh < OH; ++oh)
        for (int ow = 0; ow < OW; ++ow) {
          double s = b.at({co});
          for (int ci = 0; ci < 3; ++ci)
            for (int kh = 0; kh < 3; ++kh)
              for (int kw = 0; kw < 2; ++kw) {
                const int ih = oh * 2 - 1 + kh * 2, iw = ow - 2 + kw;
                if (ih < 0 || ih >= 7 || iw < 0 || iw >= 6) continue;
                s += double(x.at({n, ci, ih, iw})) * w.at({co, ci, kh, kw});
              }
          ASSERT_NEAR(y.at({n, co, oh, ow}), s, 1e-5);
        }
}

TEST(OpsConv, ConvTranspose1dMatchesScatterLoop) {
  Tensor x = rnd({2, 3, 5}, 4), w = rnd({3, 4, 3}, 5), b = rnd({4}, 6);
  const int64_t stride = 2, pad = 1, opad = 1, dil = 2;
  Tensor y = conv_transpose1d(x, w, b, stride, pad, opad, dil);
  const int64_t OL = (5 - 1) * stride - 2 * pad + dil * 2 + opad + 1;
  ASSERT_EQ(y.shape(), (Shape{2, 4, OL}));
  std::vector<double> ref(2 * 4 * OL);
  for (int n = 0; n < 2; ++n)
    for (int co = 0; co < 4; ++co)
      for (int o = 0; o < OL; ++o) ref[(n * 4 + co) * OL + o] = b.at({co});
  for (int n = 0; n < 2; ++n)
    for (int ci = 0; ci < 3; ++ci)
      for (int l = 0; l < 5; ++l)
        for (int co = 0; co < 4; ++co)
          for (int k = 0; k < 3; ++k) {
            const int64_t o = l * stride - pad + k * dil;
            if (o >= 0 && o < OL) ref[(n * 4 + co) * OL + o] += double(x.at({n, ci, l})) * w.at({ci, co, k});
          }
  for (size_t i = 0; i < ref.size(); ++i) ASSERT_NEAR(y.data()[i], ref[i], 1e-5);
}

// Tolerances: sums of <= 27 products of size 1; default atol 1e-3 / rtol 1e-2.
TEST(OpsConv, ConvGradients) {
  Tensor x = rnd({2, 3, 7, 6}, 7), w = rnd({4, 3, 3, 2}, 8), b = rnd({4}, 9);
  EXPECT_TRUE(gradcheck([](const V& v) { return conv2d(v[0], v[1], v[2]); }, {x, w, b}));
  EXPECT_TRUE(gradcheck([](const V& v) { return conv2d(v[0], v[1], v[2], Int2{2, 1}, Int2{1, 2}, Int2{2, 1}); },
                        {x, w, b}));
  EXPECT_TRUE(gradcheck([](const V& v) { return conv2d(v[0], v[1], Tensor(), 2, 1); }, {x, w}));
  Tensor x1 = rnd({2, 3, 11}, 10), w1 = rnd({5, 3, 3}, 11), b1 = rnd({5}, 12);
  EXPECT_TRUE(gradcheck([](const V& v) { return conv1d(v[0], v[1], v[2], 2, 1, 2); }, {x1, w1, b1}));
  EXPECT_TRUE(gradcheck([](const V& v) { return conv1d(v[0], v[1], v[2]); }, {x1, w1, b1}));
  Tensor wt = rnd({3, 5, 4}, 13);
  EXPECT_TRUE(gradcheck([](const V& v) { return conv_transpose1d(v[0], v[1], v[2], 2, 1, 1); },
                        {x1, wt, b1}));
  EXPECT_TRUE(gradcheck([](const V& v) { return conv_transpose1d(v[0], v[1], v[2], 1, 0, 0, 2); },
                        {x1, wt, b1}));
}

TEST(OpsConv, PoolValuesAndGradients) {
  Tensor x = from_vector({1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16}, {1, 1, 4, 4});
  EXPECT_EQ(max_pool2d(x, 2).to_vector(), (std::vector<float>{6, 8, 14, 16}));
  EXPECT_EQ(avg_pool2d(x, 2).to_vector(), (std::vector<float>{3.5, 5.5, 11.5, 13.5}));
  EXPECT_EQ(global_avg_pool2d(x).shape(), (Shape{1, 1, 1, 1}));
  EXPECT_FLOAT_EQ(global_avg_pool2d(x).item(), 8.5f);
  // padding: the corner window of a 3x3/stride 2/pad 1 avg pool sees 4 real values out of 9
  EXPECT_FLOAT_EQ(avg_pool2d(x, 3, 2, 1).at({0, 0, 0, 0}), (1 + 2 + 5 + 6) / 9.f);
  Tensor r = rnd({2, 3, 9, 7}, 14), d = distinct({2, 3, 9, 7}, 15);
  EXPECT_TRUE(gradcheck([](const V& v) { return max_pool2d(v[0], 3, 2, 1); }, {d}));
  EXPECT_TRUE(gradcheck([](const V& v) { return max_pool2d(v[0], 2); }, {d}));
  EXPECT_TRUE(gradcheck([](const V& v) { return avg_pool2d(v[0], 3, 2, 1); }, {r}));
  EXPECT_TRUE(gradcheck([](const V& v) { return global_avg_pool2d(v[0]); }, {r}));
}

TEST(OpsConv, Errors) {
  try {
    conv2d(zeros({2, 3, 5, 5}), zeros({4, 2, 3, 3}), Tensor());
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("conv2d: input (2,3,5,5) and weight (4,2,3,3)"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(conv2d(zeros({2, 3, 2, 2}), zeros({4, 3, 3, 3}), Tensor()), Error);  // empty output
  EXPECT_THROW(conv2d(zeros({2, 3, 5, 5}), zeros({4, 3, 3, 3}), zeros({3})), Error);
  EXPECT_THROW(conv1d(zeros({2, 3, 5}), zeros({4, 3, 3, 1}), Tensor()), Error);
  EXPECT_THROW(conv_transpose1d(zeros({2, 3, 5}), zeros({4, 3, 3}), Tensor()), Error);
  EXPECT_THROW(max_pool2d(zeros({2, 3, 5}), 2), Error);
  EXPECT_THROW(max_pool2d(zeros({1, 1, 4, 4}), 2, 2, 2), Error);  // pad > kernel/2
  EXPECT_THROW(global_avg_pool2d(zeros({1, 0, 4, 4})), Error);
}
