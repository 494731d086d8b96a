// clip_grad_norm_: total L2 norm over all gradients, scaling by max_norm / (total + 1e-6).
#include "ipress/optim/clip.h"

#include <gtest/gtest.h>

#include "ipress/base/error.h"

using namespace ipress;

TEST(ClipGradNorm, ScalesWhenAboveAndReturnsTotalNorm) {
  Tensor a = zeros({2}).set_requires_grad(), b = zeros({1}).set_requires_grad(), c = zeros({3}).set_requires_grad();
  a.set_grad(from_vector({3.f, 4.f}));
  b.set_grad(from_vector({12.f}));  // total sqrt(9 + 16 + 144) = 13; c has no gradient
  const Tensor caller_handle = a.grad();
  const double total = optim::clip_grad_norm_({a, b, c}, 6.5);
  EXPECT_DOUBLE_EQ(total, 13.0);
  const double coef = 6.5 / (13.0 + 1e-6);
  EXPECT_NEAR(a.grad().to_vector()[0], 3 * coef, 1e-6);
  EXPECT_NEAR(a.grad().to_vector()[1], 4 * coef, 1e-6);
  EXPECT_NEAR(b.grad().to_vector()[0], 12 * coef, 1e-6);
  EXPECT_FALSE(c.grad().defined());
  EXPECT_EQ(caller_handle.to_vector(), (std::vector<float>{3.f, 4.f}));  // old tensor untouched
}

TEST(ClipGradNorm, LeavesGradientsBelowTheLimit) {
  Tensor a = zeros({2}).set_requires_grad();
  a.set_grad(from_vector({0.3f, 0.4f}));
  EXPECT_NEAR(optim::clip_grad_norm_({a}, 1.0), 0.5, 1e-7);
  EXPECT_EQ(a.grad().to_vector(), (std::vector<float>{0.3f, 0.4f}));
  EXPECT_THROW(optim::clip_grad_norm_({a}, 0.0), Error);
}
