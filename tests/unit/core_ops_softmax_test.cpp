// softmax / log_softmax over any dim, dropout, fused attention, spatial softmax.
#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/core/ops.h"
#include "support/gradcheck.h"

using namespace ipress;
using ipress::testing::gradcheck;
using V = std::vector<Tensor>;

namespace {
Tensor rnd(const Shape& s, uint64_t seed, float lo = -2.f, float hi = 2.f) {
  Generator g(seed);
  return uniform(s, lo, hi, g);
}
}  // namespace

TEST(OpsSoftmax, ValuesOverAnyDim) {
  Tensor x = rnd({3, 5, 7}, 1);
  for (int64_t dim : {0, 1, 2, -1}) {
    Tensor y = softmax(x, dim), ly = log_softmax(x, dim);
    const int64_t d = dim < 0 ? dim + 3 : dim;
    // at index (2,3,4): exp(x) / sum over dim
    int64_t idx[3] = {2, 3, 4};
    double z = 0;
    for (int64_t k = 0; k < x.dim(d); ++k) {
      int64_t j[3] = {idx[0], idx[1], idx[2]};
      j[d] = k;
      z += std::exp(double(x.at({j[0], j[1], j[2]})));
    }
    const double want = std::exp(double(x.at({2, 3, 4}))) / z;
    EXPECT_NEAR(y.at({2, 3, 4}), want, 1e-6) << dim;
    EXPECT_NEAR(ly.at({2, 3, 4}), std::log(want), 1e-5) << dim;
  }
}

TEST(OpsSoftmax, Gradients) {
  Tensor x = rnd({3, 5, 7}, 2);
  for (int64_t dim : {0, 1, -1}) {
    EXPECT_TRUE(gradcheck([dim](const V& v) { return softmax(v[0], dim); }, {x})) << dim;
    EXPECT_TRUE(gradcheck([dim](const V& v) { return log_softmax(v[0], dim); }, {x})) << dim;
  }
}

TEST(OpsSoftmax, DropoutMaskScaleAndGradient) {
  Tensor x = ones({200, 50});
  Generator g(3);
  Tensor y = dropout(x, 0.25f, true, g);
  int zeros_count = 0;
  for (float v : y.to_vector()) {
    if (v == 0.f) ++zeros_count;
    else EXPECT_FLOAT_EQ(v, 1.f / 0.75f);
  }
  EXPECT_NEAR(zeros_count / 10000.0, 0.25, 0.02);  // binomial sd 0.0043
  Generator g2(3);
  EXPECT_EQ(dropout(x, 0.25f, true, g2).to_vector(), y.to_vector());  // same seed, same mask
  Generator g3(4);
  EXPECT_TRUE(dropout(x, 0.25f, false, g3).is_same(x));  // eval: identity
  Tensor r = rnd({3, 5, 7}, 5);
  EXPECT_TRUE(gradcheck(
      [](const V& v) {
        Generator gen(11);  // the same mask at every evaluation
        return dropout(v[0], 0.4f, true, gen);
      },
      {r}));
  EXPECT_THROW(dropout(x, 1.f, true, g), Error);
}

TEST(OpsSoftmax, AttentionMatchesComposedOps) {
  Tensor q = rnd({2, 3, 5, 4}, 6), k = rnd({2, 3, 7, 4}, 7), v = rnd({2, 3, 7, 6}, 8);
  Tensor fused = scaled_dot_product_attention(q, k, v);
  Tensor ref = matmul(softmax(mul(matmul(q, transpose(k, -1, -2)), 0.5f), -1), v);
  ASSERT_EQ(fused.shape(), (Shape{2, 3, 5, 6}));
  for (int64_t i = 0; i < fused.numel(); ++i) EXPECT_NEAR(fused.data()[i], ref.data()[i], 1e-5);
  EXPECT_TRUE(gradcheck([](const V& t) { return scaled_dot_product_attention(t[0], t[1], t[2]); },
                        {q, k, v}));
  EXPECT_TRUE(gradcheck([](const V& t) { return scaled_dot_product_attention(t[0], t[1], t[2], 0.7f); },
                        {rnd({3, 5, 3}, 9), rnd({3, 4, 3}, 10), rnd({3, 4, 2}, 11)}));
  EXPECT_THROW(scaled_dot_product_attention(zeros({2, 5, 4}), zeros({2, 7, 3}), zeros({2, 7, 6})), Error);
  EXPECT_THROW(scaled_dot_product_attention(zeros({2, 5, 4}), zeros({2, 7, 4}), zeros({2, 6, 6})), Error);
}

// Heads side by side in the last dim: the values and gradients of permuting them out, the
// packed attention and merging back (the composition HF's ASTSelfAttention writes).
TEST(OpsSoftmax, AttentionHeadsMatchesPermutedAttention) {
  const int64_t B = 2, H = 3, Lq = 5, Lk = 7, D = 4, Dv = 2;
  auto heads_out = [&](const Tensor& x, int64_t L, int64_t d) {
    return permute(reshape(x, {B, L, H, d}), {0, 2, 1, 3});
  };
  auto composed = [&](const V& t) {
    Tensor o = scaled_dot_product_attention(heads_out(t[0], Lq, D), heads_out(t[1], Lk, D),
                                            heads_out(t[2], Lk, Dv), 0.6f);
    return reshape(permute(o, {0, 2, 1, 3}), {B, Lq, H * Dv});
  };
  auto fused = [&](const V& t) { return scaled_dot_product_attention_heads(t[0], t[1], t[2], H, 0.6f); };
  const V in = {rnd({B, Lq, H * D}, 12), rnd({B, Lk, H * D}, 13), rnd({B, Lk, H * Dv}, 14)};
  V a = in, b = in;
  for (auto& t : a) t = t.detach().clone().set_requires_grad();
  for (auto& t : b) t = t.detach().clone().set_requires_grad();
  Tensor ya = fused(a), yb = composed(b);
  ASSERT_EQ(ya.shape(), (Shape{B, Lq, H * Dv}));
  EXPECT_EQ(ya.to_vector(), yb.to_vector());
  Tensor w = rnd({B, Lq, H * Dv}, 15);
  sum(mul(ya, w)).backward();
  sum(mul(yb, w)).backward();
  for (int i = 0; i < 3; ++i) EXPECT_EQ(a[i].grad().to_vector(), b[i].grad().to_vector()) << i;
  EXPECT_TRUE(gradcheck(fused, in));
  // Default scale 1/sqrt(D), like the packed op.
  Tensor d = scaled_dot_product_attention_heads(in[0], in[1], in[2], H);
  Tensor e = reshape(permute(scaled_dot_product_attention(heads_out(in[0], Lq, D), heads_out(in[1], Lk, D),
                                                          heads_out(in[2], Lk, Dv)),
                             {0, 2, 1, 3}),
                     {B, Lq, H * Dv});
  EXPECT_EQ(d.to_vector(), e.to_vector());
  EXPECT_THROW(scaled_dot_product_attention_heads(in[0], in[1], in[2], 5), Error);  // 12 % 5
  EXPECT_THROW(scaled_dot_product_attention_heads(in[0], in[1], zeros({B, Lk + 1, H * Dv}), H), Error);
  EXPECT_THROW(scaled_dot_product_attention_heads(in[0], in[1], in[2], 0), Error);
}

TEST(OpsSoftmax, SpatialSoftmaxExpectedCoordinates) {
  // A sharp peak at (h=1, w=3) of a 3x4 map gives keypoint (x, y) = (linspace(-1,1,4)[3],
  // linspace(-1,1,3)[1]) = (1, 0).
  Tensor f = full({1, 2, 3, 4}, -50.f);
  f.data()[1 * 4 + 3] = 50.f;           // channel 0
  f.data()[12 + 2 * 4 + 0] = 50.f;      // channel 1 at (h=2, w=0) -> (-1, 1)
  Tensor kp = spatial_softmax(f);
  ASSERT_EQ(kp.shape(), (Shape{1, 2, 2}));
  EXPECT_NEAR(kp.at({0, 0, 0}), 1.f, 1e-5);
  EXPECT_NEAR(kp.at({0, 0, 1}), 0.f, 1e-5);
  EXPECT_NEAR(kp.at({0, 1, 0}), -1.f, 1e-5);
  EXPECT_NEAR(kp.at({0, 1, 1}), 1.f, 1e-5);
  // A constant map gives the centre.
  Tensor c = spatial_softmax(zeros({2, 3, 5, 7}));
  for (float v : c.to_vector()) EXPECT_NEAR(v, 0.f, 1e-6);
  // General values: sum_i softmax_i * pos_i computed directly.
  Tensor x = rnd({2, 3, 5, 7}, 12);
  Tensor y = spatial_softmax(x);
  double z = 0, ex = 0, ey = 0;
  for (int h = 0; h < 5; ++h)
    for (int w = 0; w < 7; ++w) {
      const double e = std::exp(double(x.at({1, 2, h, w})));
      z += e;
      ex += e * (-1 + 2.0 * w / 6);
      ey += e * (-1 + 2.0 * h / 4);
    }
  EXPECT_NEAR(y.at({1, 2, 0}), ex / z, 1e-6);
  EXPECT_NEAR(y.at({1, 2, 1}), ey / z, 1e-6);
  EXPECT_TRUE(gradcheck([](const V& v) { return spatial_softmax(v[0]); }, {x}));
  EXPECT_THROW(spatial_softmax(zeros({2, 3, 5})), Error);
}

TEST(OpsSoftmax, OneAndTwoThreadsAgree) {
  Tensor x = rnd({8, 32, 12, 15}, 13);
  set_num_threads(1);
  const auto a = spatial_softmax(x).to_vector();
  const auto s1 = softmax(x, 1).to_vector();
  set_num_threads(2);
  const auto b = spatial_softmax(x).to_vector();
  const auto s2 = softmax(x, 1).to_vector();
  set_num_threads(0);
  EXPECT_EQ(a, b);
  EXPECT_EQ(s1, s2);
}
