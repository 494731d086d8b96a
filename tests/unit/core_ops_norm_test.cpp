// batch_norm (train/eval, running statistics), group_norm, layer_norm: values against direct
// formulas, gradients, errors.
#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/core/ops.h"
#include "support/gradcheck.h"

using namespace ipress;
using ipress::testing::GradcheckOptions;
using ipress::testing::gradcheck;
using V = std::vector<Tensor>;

namespace {
Tensor rnd(const Shape& s, uint64_t seed, float lo = -1.f, float hi = 1.f) {
  Generator g(seed);
  return uniform(s, lo, hi, g);
}
}  // namespace

TEST(OpsNorm, BatchNormTrainValuesAndRunningStats) {
  const int64_t N = 2, C = 3, H = 5, W = 7, M = N * H * W;
  Tensor x = rnd({N, C, H, W}, 1, -2.f, 3.f), gamma = rnd({C}, 2), beta = rnd({C}, 3);
  Tensor rm = from_vector({0.5f, -0.5f, 0.f}), rv = from_vector({1.f, 2.f, 0.5f});
  const auto rm0 = rm.to_vector(), rv0 = rv.to_vector();
  const float momentum = 0.1f, eps = 1e-5f;
  Tensor y = batch_norm(x, gamma, beta, rm, rv, true, momentum, eps);
  for (int64_t c = 0; c < C; ++c) {
    double mean = 0, var = 0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t i = 0; i < H * W; ++i) mean += x.data()[(n * C + c) * H * W + i];
    mean /= M;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t i = 0; i < H * W; ++i) {
        const double d = x.data()[(n * C + c) * H * W + i] - mean;
        var += d * d;
      }
    const double biased = var / M, unbiased = var / (M - 1);
    EXPECT_NEAR(rm.data()[c], (1 - momentum) * rm0[c] + momentum * mean, 1e-6);
    EXPECT_NEAR(rv.data()[c], (1 - momentum) * rv0[c] + momentum * unbiased, 1e-5);
    const int64_t at = (1 * C + c) * H * W + 17;
    EXPECT_NEAR(y.data()[at],
                (x.data()[at] - mean) / std::sqrt(biased + eps) * gamma.data()[c] + beta.data()[c],
                1e-5);
  }
}

TEST(OpsNorm, BatchNormEvalUsesRunningStats) {
  Tensor x = rnd({2, 3, 4}, 4), gamma = rnd({3}, 5), beta = rnd({3}, 6);
  Tensor rm = from_vector({0.1f, -0.2f, 0.3f}), rv = from_vector({0.5f, 1.5f, 2.f});
  Tensor y = batch_norm(x, gamma, beta, rm, rv, false);
  const int64_t at = (1 * 3 + 2) * 4 + 3;  // n=1, c=2, s=3
  EXPECT_NEAR(y.data()[at], (x.data()[at] - 0.3f) / std::sqrt(2.f + 1e-5f) * gamma.at({2}) + beta.at({2}),
              1e-6);
  EXPECT_FLOAT_EQ(rm.at({0}), 0.1f);  // eval does not update
}

// Tolerances: normalised outputs of size ~1, default atol 1e-3 / rtol 1e-2.
TEST(OpsNorm, BatchNormGradients) {
  Tensor x = rnd({2, 3, 5, 7}, 7, -2.f, 3.f), gamma = rnd({3}, 8), beta = rnd({3}, 9);
  Tensor rm = zeros({3}), rv = ones({3});
  EXPECT_TRUE(gradcheck([&](const V& v) { return batch_norm(v[0], v[1], v[2], rm, rv, true); },
                        {x, gamma, beta}));
  EXPECT_TRUE(gradcheck([&](const V& v) { return batch_norm(v[0], v[1], v[2], rm, rv, false); },
                        {x, gamma, beta}));
  EXPECT_TRUE(gradcheck([](const V& v) { return batch_norm(v[0], Tensor(), Tensor(), Tensor(), Tensor(), true); },
                        {rnd({4, 3}, 10)}));
}

TEST(OpsNorm, GroupNormValuesAndGradients) {
  const int64_t N = 2, C = 6, S = 5, G = 3;
  Tensor x = rnd({N, C, S}, 11, -2.f, 3.f), gamma = rnd({C}, 12), beta = rnd({C}, 13);
  Tensor y = group_norm(x, G, gamma, beta);
  // group 1 of sample 1: channels 2,3
  double mean = 0, var = 0;
  for (int c = 2; c < 4; ++c)
    for (int s = 0; s < S; ++s) mean += x.at({1, c, s});
  mean /= 2 * S;
  for (int c = 2; c < 4; ++c)
    for (int s = 0; s < S; ++s) var += std::pow(x.at({1, c, s}) - mean, 2);
  var /= 2 * S;
  EXPECT_NEAR(y.at({1, 3, 4}), (x.at({1, 3, 4}) - mean) / std::sqrt(var + 1e-5) * gamma.at({3}) + beta.at({3}),
              1e-5);
  EXPECT_TRUE(gradcheck([](const V& v) { return group_norm(v[0], 3, v[1], v[2]); }, {x, gamma, beta}));
  EXPECT_TRUE(gradcheck([](const V& v) { return group_norm(v[0], 2, v[1], v[2]); },
                        {rnd({2, 4, 3, 5}, 14), rnd({4}, 15), rnd({4}, 16)}));
}

TEST(OpsNorm, LayerNormValuesAndGradients) {
  Tensor x = rnd({3, 5, 7}, 17, -2.f, 3.f), gamma = rnd({7}, 18), beta = rnd({7}, 19);
  Tensor y = layer_norm(x, {7}, gamma, beta);
  double mean = 0, var = 0;
  for (int d = 0; d < 7; ++d) mean += x.at({2, 4, d});
  mean /= 7;
  for (int d = 0; d < 7; ++d) var += std::pow(x.at({2, 4, d}) - mean, 2);
  var /= 7;
  EXPECT_NEAR(y.at({2, 4, 1}), (x.at({2, 4, 1}) - mean) / std::sqrt(var + 1e-5) * gamma.at({1}) + beta.at({1}),
              1e-5);
  EXPECT_TRUE(gradcheck([](const V& v) { return layer_norm(v[0], {7}, v[1], v[2]); }, {x, gamma, beta}));
  EXPECT_TRUE(gradcheck([](const V& v) { return layer_norm(v[0], {5, 7}, v[1], v[2]); },
                        {x, rnd({5, 7}, 20), rnd({5, 7}, 21)}));
  EXPECT_TRUE(gradcheck([](const V& v) { return layer_norm(v[0], {7}, Tensor(), Tensor()); }, {x}));
}

TEST(OpsNorm, Errors) {
  EXPECT_THROW(batch_norm(zeros({2, 3}), zeros({4}), Tensor(), Tensor(), Tensor(), true), Error);
  EXPECT_THROW(batch_norm(zeros({1, 3}), Tensor(), Tensor(), Tensor(), Tensor(), true), Error);
  EXPECT_THROW(batch_norm(zeros({2, 3}), Tensor(), Tensor(), Tensor(), Tensor(), false), Error);
  try {
    group_norm(zeros({2, 6, 4}), 4, Tensor(), Tensor());
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "group_norm: 4 groups do not divide the 6 channels of input (2,6,4)");
  }
  EXPECT_THROW(layer_norm(zeros({2, 6}), {5}, Tensor(), Tensor()), Error);
  EXPECT_THROW(layer_norm(zeros({2, 6}), {6}, zeros({5}), Tensor()), Error);
}
