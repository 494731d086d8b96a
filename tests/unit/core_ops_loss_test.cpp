// Losses: values against direct formulas, gradients (w.r.t. predictions), errors.
#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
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

TEST(OpsLoss, MseLoss) {
  Tensor p = rnd({3, 5, 7}, 1), t = rnd({3, 5, 7}, 2);
  double ref = 0;
  for (int64_t i = 0; i < p.numel(); ++i) ref += std::pow(double(p.data()[i]) - t.data()[i], 2);
  EXPECT_NEAR(mse_loss(p, t).item(), ref / p.numel(), 1e-6);
  EXPECT_TRUE(gradcheck([t](const V& v) { return mse_loss(v[0], t); }, {p}));
  EXPECT_THROW(mse_loss(p, zeros({3, 5})), Error);
}

TEST(OpsLoss, CrossEntropy) {
  Tensor logits = rnd({5, 7}, 3);
  const std::vector<int64_t> targets = {0, 6, 3, 3, 1};
  Tensor w = rnd({7}, 4, 0.2f, 2.f);
  double ref = 0, refw = 0, wsum = 0;
  for (int i = 0; i < 5; ++i) {
    double z = 0;
    for (int j = 0; j < 7; ++j) z += std::exp(double(logits.at({i, j})));
    const double nll = -(logits.at({i, int(targets[i])}) - std::log(z));
    ref += nll / 5;
    refw += w.at({targets[i]}) * nll;
    wsum += w.at({targets[i]});
  }
  EXPECT_NEAR(cross_entropy(logits, targets).item(), ref, 1e-5);
  EXPECT_NEAR(cross_entropy(logits, targets, w).item(), refw / wsum, 1e-5);
  EXPECT_TRUE(gradcheck([&](const V& v) { return cross_entropy(v[0], targets); }, {logits}));
  EXPECT_TRUE(gradcheck([&](const V& v) { return cross_entropy(v[0], targets, w); }, {logits}));
  try {
    cross_entropy(logits, {0, 7, 1, 1, 1});
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "cross_entropy: target 7 at row 1 outside [0, 7)");
  }
  EXPECT_THROW(cross_entropy(logits, {0, 1}), Error);
  EXPECT_THROW(cross_entropy(rnd({5}, 5), {0}), Error);
}

TEST(OpsLoss, BceWithLogits) {
  Tensor x = rnd({6, 3}, 6, -4.f, 4.f);
  Tensor t = rnd({6, 3}, 7, 0.f, 1.f);  // soft targets are allowed
  Tensor pw = from_vector({0.5f, 2.f, 3.f});
  double ref = 0, refw = 0;
  for (int i = 0; i < 6; ++i)
    for (int c = 0; c < 3; ++c) {
      const double xv = x.at({i, c}), tv = t.at({i, c});
      const double s = 1 / (1 + std::exp(-xv));
      ref += -(tv * std::log(s) + (1 - tv) * std::log(1 - s)) / 18;
      refw += -(pw.at({c}) * tv * std::log(s) + (1 - tv) * std::log(1 - s)) / 18;
    }
  EXPECT_NEAR(bce_with_logits(x, t).item(), ref, 1e-5);
  EXPECT_NEAR(bce_with_logits(x, t, pw).item(), refw, 1e-5);
  EXPECT_TRUE(gradcheck([t](const V& v) { return bce_with_logits(v[0], t); }, {x}));
  EXPECT_TRUE(gradcheck([t, pw](const V& v) { return bce_with_logits(v[0], t, pw); }, {x}));
  // Large logits stay finite.
  EXPECT_TRUE(std::isfinite(bce_with_logits(from_vector({100.f, -100.f}), from_vector({0.f, 1.f})).item()));
  EXPECT_THROW(bce_with_logits(x, zeros({6})), Error);
  EXPECT_THROW(bce_with_logits(x, t, zeros({2})), Error);
}
