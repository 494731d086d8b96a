// The tape: accumulation, shared subexpressions, detach, NoGradGuard and misuse messages.
#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"

using namespace ipress;

#define EXPECT_ERROR_CONTAINS(statement, text)                                   \
  do {                                                                           \
    try {                                                                        \
      statement;                                                                 \
      ADD_FAILURE() << "no ipress::Error thrown by " #statement;                 \
    } catch (const ipress::Error& e) {                                           \
      EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what(); \
    }                                                                            \
  } while (0)

TEST(Autograd, LeafFlagsAndOpOutputs) {
  Tensor x = from_vector({1, 2, 3}).set_requires_grad();
  EXPECT_TRUE(x.is_leaf());
  EXPECT_TRUE(x.requires_grad());
  Tensor y = mul(x, 2.f);
  EXPECT_FALSE(y.is_leaf());
  EXPECT_TRUE(y.requires_grad());
  EXPECT_EQ(y.op_name(), "mul_scalar");
  Tensor c = from_vector({1, 2, 3});
  EXPECT_FALSE(add(c, c).requires_grad());
  EXPECT_TRUE(add(c, c).is_leaf());
}

TEST(Autograd, GradientsAccumulateAcrossBackwardCalls) {
  Tensor x = from_vector({1, 2, 3}).set_requires_grad();
  Tensor loss = sum(mul(x, x));  // d/dx = 2x
  loss.backward();
  EXPECT_EQ(x.grad().to_vector(), (std::vector<float>{2, 4, 6}));
  loss.backward();  // the graph is kept: gradients add up, as PyTorch with retain_graph
  EXPECT_EQ(x.grad().to_vector(), (std::vector<float>{4, 8, 12}));
  sum(mul(x, 3.f)).backward();  // a second graph adds 3
  EXPECT_EQ(x.grad().to_vector(), (std::vector<float>{7, 11, 15}));
  x.zero_grad();
  EXPECT_FALSE(x.grad().defined());
  sum(x).backward();
  EXPECT_EQ(x.grad().to_vector(), (std::vector<float>{1, 1, 1}));
}

TEST(Autograd, SharedSubexpressionsSumTheirGradients) {
  // y = a * b, z = y + y * a  ->  dz/da = b + 2ab, dz/db = a + a^2
  Tensor a = from_vector({2.f}).set_requires_grad();
  Tensor b = from_vector({3.f}).set_requires_grad();
  Tensor y = mul(a, b);
  Tensor z = add(y, mul(y, a));
  z.backward();
  EXPECT_FLOAT_EQ(a.grad().item(), 3.f + 2 * 2 * 3);
  EXPECT_FLOAT_EQ(b.grad().item(), 2.f + 4.f);
}

TEST(Autograd, GradientBuffersDoNotAlias) {
  // add() hands the same gradient to both inputs; accumulating into one must not change the other.
  Tensor a = from_vector({1, 1}).set_requires_grad();
  Tensor b = from_vector({1, 1}).set_requires_grad();
  sum(add(a, b)).backward();
  sum(mul(a, 5.f)).backward();
  EXPECT_EQ(a.grad().to_vector(), (std::vector<float>{6, 6}));
  EXPECT_EQ(b.grad().to_vector(), (std::vector<float>{1, 1}));
}

TEST(Autograd, OnlyGradientsNoOneElseHoldsAreAdoptedOrSummedInPlace) {
  // backward keeps a fresh gradient as the leaf's buffer and sums into a buffer only it holds;
  // a gradient the caller, a view or another input still holds is copied first
  const Tensor g = from_vector({1, 2, 3, 4});
  Tensor x = from_vector({0, 0, 0, 0}).set_requires_grad();
  x.backward(g);  // a leaf given the caller's gradient
  EXPECT_FALSE(x.grad().shares_storage(g));
  Tensor v = from_vector({0, 0, 0, 0}).set_requires_grad();
  reshape(v, {2, 2}).backward(reshape(g, {2, 2}));  // passed through as a view of the caller's
  EXPECT_FALSE(v.grad().shares_storage(g));
  Tensor w = from_vector({0, 0, 0, 0}).set_requires_grad();
  Tensor z = mul(w, 1.f);
  add(z, z).backward(g);  // z's gradient: the caller's, twice
  EXPECT_EQ(g.to_vector(), (std::vector<float>{1, 2, 3, 4}));
  EXPECT_EQ(w.grad().to_vector(), (std::vector<float>{2, 4, 6, 8}));
  Tensor u = from_vector({0, 0, 0, 0}).set_requires_grad();
  add(mul(u, 2.f), mul(u, 3.f)).backward(g);  // two fresh gradients: the first kept, the second added
  EXPECT_EQ(u.grad().to_vector(), (std::vector<float>{5, 10, 15, 20}));
  for (Tensor* t : {&x, &v, &w, &u}) {
    EXPECT_FALSE(t->grad().shares_storage(g));
    EXPECT_FALSE(t->grad().shares_storage(*t));
  }
  EXPECT_EQ(g.to_vector(), (std::vector<float>{1, 2, 3, 4}));
  EXPECT_EQ(x.grad().to_vector(), g.to_vector());
  EXPECT_EQ(v.grad().to_vector(), g.to_vector());
}

TEST(Autograd, DetachAndNoGradGuardStopGradients) {
  Tensor x = from_vector({1, 2}).set_requires_grad();
  Tensor d = x.detach();
  EXPECT_FALSE(d.requires_grad());
  EXPECT_TRUE(d.shares_storage(x));
  Tensor y = add(mul(x, 2.f), mul(d, 10.f));  // only the first term reaches x
  sum(y).backward();
  EXPECT_EQ(x.grad().to_vector(), (std::vector<float>{2, 2}));
  {
    NoGradGuard guard;
    EXPECT_FALSE(grad_enabled());
    Tensor z = mul(x, 3.f);
    EXPECT_FALSE(z.requires_grad());
    {
      NoGradGuard nested;
    }
    EXPECT_FALSE(grad_enabled());
  }
  EXPECT_TRUE(grad_enabled());
  EXPECT_TRUE(mul(x, 3.f).requires_grad());
}

TEST(Autograd, BackwardWithExplicitGradient) {
  Tensor x = from_vector({1, 2, 3}).set_requires_grad();
  Tensor y = mul(x, x);
  y.backward(from_vector({1, 0, -1}));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<float>{2, 0, -6}));
}

TEST(Autograd, DeepChainDoesNotOverflow) {
  Tensor x = from_vector({1.f}).set_requires_grad();
  Tensor y = x;
  for (int i = 0; i < 20000; ++i) y = add(y, 1e-4f);
  y.backward();
  EXPECT_FLOAT_EQ(x.grad().item(), 1.f);
}

TEST(Autograd, MisuseMessages) {
  Tensor x = ones({2, 3}).set_requires_grad();
  Tensor y = mul(x, 2.f);
  EXPECT_ERROR_CONTAINS(y.backward(),
                        "backward: output has shape (2,3); pass a gradient for non-scalar outputs");
  EXPECT_ERROR_CONTAINS(y.backward(ones({3})), "backward: gradient has shape (3)");
  EXPECT_ERROR_CONTAINS(sum(ones({2})).backward(), "does not require grad");
  EXPECT_ERROR_CONTAINS(y.set_requires_grad(false), "not a leaf");
  EXPECT_ERROR_CONTAINS(x.set_grad(ones({3})), "set_grad: gradient shape (3)");
}

#include "support/gradcheck.h"

// The checker itself must be able to fail: an op whose backward is off by 10 % is caught, and
// record_op carries a custom backward exactly.
TEST(Autograd, GradcheckCatchesAWrongBackward) {
  auto cube = [](float factor) {
    return [factor](const std::vector<Tensor>& v) {
      const Tensor& x = v[0];
      Tensor out = empty(x.shape());
      for (int64_t i = 0; i < x.numel(); ++i) out.data()[i] = x.data()[i] * x.data()[i] * x.data()[i];
      if (needs_grad({&x})) {
        Tensor xs = x.detach();
        record_op("cube", out, {x}, [xs, factor](const Tensor& g) {
          Tensor dx = empty(xs.shape());
          for (int64_t i = 0; i < xs.numel(); ++i)
            dx.data()[i] = factor * 3.f * xs.data()[i] * xs.data()[i] * g.data()[i];
          return std::vector<Tensor>{dx};
        });
      }
      return out;
    };
  };
  Generator gen(3);
  Tensor x = uniform({3, 5, 7}, 0.5f, 2.f, gen);
  EXPECT_TRUE(ipress::testing::gradcheck(cube(1.f), {x}));
  EXPECT_FALSE(ipress::testing::gradcheck(cube(1.1f), {x}));
}

// A small network end to end through the tape: gradients of every parameter of
// conv -> group_norm -> mish -> max_pool -> flatten -> linear -> log_softmax-based loss agree
// with central differences (tolerance atol 2e-3, rtol 2e-2: several float ops deep).
TEST(Autograd, CompositeNetworkGradients) {
  Generator gen(21);
  Tensor x = uniform({2, 3, 6, 5}, -1.f, 1.f, gen);
  Tensor w1 = uniform({4, 3, 3, 3}, -0.5f, 0.5f, gen), b1 = uniform({4}, -0.1f, 0.1f, gen);
  Tensor gam = uniform({4}, 0.5f, 1.5f, gen), bet = uniform({4}, -0.1f, 0.1f, gen);
  Tensor w2 = uniform({3, 4 * 3 * 2}, -0.5f, 0.5f, gen), b2 = uniform({3}, -0.1f, 0.1f, gen);
  const std::vector<int64_t> targets = {2, 0};
  auto net = [&targets](const std::vector<Tensor>& p) {
    Tensor h = conv2d(p[0], p[1], p[2], 1, 1);
    h = mish(group_norm(h, 2, p[3], p[4]));
    h = flatten(max_pool2d(h, 2), 1);
    Tensor logits = linear(h, p[5], p[6]);
    return add(cross_entropy(logits, targets), mul(mean(mul(logits, logits)), 0.1f));
  };
  ipress::testing::GradcheckOptions opts;
  opts.atol = 2e-3;
  opts.rtol = 2e-2;
  EXPECT_TRUE(ipress::testing::gradcheck(net, {x, w1, b1, gam, bet, w2, b2}, opts));
}

// Plain SGD on a 1-16-1 tanh MLP fits sin(x) on [-3, 3]: the tape, accumulation and
// zero_grad work together over many steps (loss falls from ~0.5 to below 0.01).
TEST(Autograd, SgdFitsASmallRegression) {
  Generator gen(5);
  Tensor x = reshape(arange(-3.f, 3.f, 0.1f), {-1, 1});
  Tensor y = empty(x.shape());
  for (int64_t i = 0; i < x.numel(); ++i) y.data()[i] = std::sin(x.data()[i]);
  Tensor w1 = uniform({16, 1}, -1.f, 1.f, gen).set_requires_grad();
  Tensor b1 = uniform({16}, -1.f, 1.f, gen).set_requires_grad();
  Tensor w2 = uniform({1, 16}, -0.25f, 0.25f, gen).set_requires_grad();
  Tensor b2 = zeros({1}).set_requires_grad();
  std::vector<Tensor> params = {w1, b1, w2, b2};
  float first = 0, last = 0;
  for (int step = 0; step < 1500; ++step) {
    Tensor loss = mse_loss(linear(tanh(linear(x, w1, b1)), w2, b2), y);
    if (step == 0) first = loss.item();
    last = loss.item();
    for (Tensor& p : params) p.zero_grad();
    loss.backward();
    NoGradGuard no_grad;
    for (Tensor& p : params) {
      float* d = p.data();
      const float* g = p.grad().data();
      for (int64_t i = 0; i < p.numel(); ++i) d[i] -= 0.1f * g[i];
    }
  }
  EXPECT_GT(first, 0.1f);
  EXPECT_LT(last, 0.01f);
}
