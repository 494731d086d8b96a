// PyTorch's default initialisations, checked statistically (they are random): support bounds,
// the bound being reached, and the variance b^2/3 of U(-b, b) within 5 % (>= 20k samples: the
// sampling error of the variance is ~0.6 %). Deterministic inits are checked exactly.
#include "ipress/nn/init.h"

#include "ipress/base/error.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "ipress/base/rng.h"
#include "ipress/nn/attention.h"
#include "ipress/nn/conv.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/norm.h"

using namespace ipress;

namespace {

void expect_uniform(const Tensor& t, double bound, const std::string& what) {
  const std::vector<float> v = t.to_vector();
  double max_abs = 0, sum = 0, sum2 = 0;
  for (float x : v) {
    max_abs = std::max(max_abs, double(std::fabs(x)));
    sum += x;
    sum2 += double(x) * x;
  }
  const double n = double(v.size());
  EXPECT_LE(max_abs, bound * (1 + 1e-6)) << what;
  EXPECT_GT(max_abs, bound * 0.99) << what;
  EXPECT_NEAR(sum / n, 0.0, 4 * bound / std::sqrt(3 * n)) << what;
  EXPECT_NEAR((sum2 / n) / (bound * bound / 3), 1.0, 0.05) << what;
}

void expect_all(const Tensor& t, float value, const std::string& what) {
  for (float x : t.to_vector()) ASSERT_EQ(x, value) << what;
}

}  // namespace

TEST(Init, LinearKaimingUniformSqrt5) {
  Generator gen(1);
  nn::Linear lin(50, 400, gen);
  expect_uniform(lin.weight, 1 / std::sqrt(50.0), "Linear.weight");
  nn::Linear wide(20, 20000, gen);
  expect_uniform(wide.bias, 1 / std::sqrt(20.0), "Linear.bias");
}

TEST(Init, ConvFansFollowPyTorch) {
  Generator gen(2);
  nn::Conv2d conv({6, 512, {3, 3}}, gen);  // fan_in = 6 * 9
  expect_uniform(conv.weight, 1 / std::sqrt(54.0), "Conv2d.weight");
  nn::Conv1d conv1({4, 20000, 5}, gen);  // fan_in = 20
  expect_uniform(conv1.bias, 1 / std::sqrt(20.0), "Conv1d.bias");
  expect_uniform(conv1.weight, 1 / std::sqrt(20.0), "Conv1d.weight");
  // Transposed: weight (Cin, Cout, K) and torch's fan_in = size(1) * K = Cout * K.
  nn::ConvTranspose1d convt({64, 16, 4, 2, 1}, gen);
  expect_uniform(convt.weight, 1 / std::sqrt(64.0), "ConvTranspose1d.weight");
  EXPECT_EQ(nn::init::fan_in(convt.weight), 64);
  EXPECT_EQ(nn::init::fan_out(convt.weight), 256);
}

TEST(Init, MultiheadAttentionXavierAndZeroBiases) {
  Generator gen(3);
  nn::MultiheadAttention mha({96, 4}, gen);
  expect_uniform(mha.in_proj_weight, std::sqrt(6.0 / (96 + 288)), "in_proj_weight");
  expect_all(mha.in_proj_bias, 0.f, "in_proj_bias");
  expect_all(mha.out_proj->bias, 0.f, "out_proj.bias");
  expect_uniform(mha.out_proj->weight, 1 / std::sqrt(96.0), "out_proj.weight");
}

TEST(Init, NormsStartAtIdentity) {
  nn::BatchNorm2d bn(5);
  expect_all(bn.weight, 1.f, "bn.weight");
  expect_all(bn.bias, 0.f, "bn.bias");
  expect_all(bn.running_mean, 0.f, "bn.running_mean");
  expect_all(bn.running_var, 1.f, "bn.running_var");
  EXPECT_EQ(bn.num_batches_tracked.ndim(), 0);
  nn::GroupNorm gn(2, 6);
  expect_all(gn.weight, 1.f, "gn.weight");
  expect_all(gn.bias, 0.f, "gn.bias");
  nn::LayerNorm ln(nn::LayerNormOptions{{3, 4}});
  EXPECT_EQ(ln.weight.shape(), Shape({3, 4}));
  expect_all(ln.weight, 1.f, "ln.weight");
}

TEST(Init, FansNeedTwoDims) {
  Tensor t = zeros({5});
  EXPECT_THROW(nn::init::fan_in(t), Error);
}
