// Elementwise ops and activations: finite-difference gradients on odd shapes with broadcasting,
// closed-form values, error messages, and 1 vs 2 threads.
#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/core/ops.h"
#include "support/gradcheck.h"

using namespace ipress;
using ipress::testing::GradcheckOptions;
using ipress::testing::gradcheck;
using V = std::vector<Tensor>;

namespace {
Tensor rnd(const Shape& s, uint64_t seed, float lo = -2.f, float hi = 2.f) {
  Generator g(seed);
  return uniform(s, lo, hi, g);
}
}  // namespace

// Tolerances: float forward, double central differences with h = 1e-3 * max(1,|x|):
// truncation O(h^2) and float rounding of ~1e-7 * |loss| / h give errors far below atol 1e-3 /
// rtol 1e-2 for these smooth ops.
TEST(OpsElementwise, BinaryGradientsWithBroadcasting) {
  const std::vector<std::pair<Shape, Shape>> cases = {
      {{3, 5, 7}, {3, 5, 7}}, {{3, 5, 7}, {7}},     {{3, 5, 7}, {5, 1}},
      {{2, 3, 1, 7}, {3, 5, 1}}, {{1}, {3, 5}},     {{4, 1}, {1, 6}}};
  int seed = 1;
  for (const auto& [sa, sb] : cases) {
    Tensor a = rnd(sa, seed++), b = rnd(sb, seed++, 0.5f, 2.f);
    EXPECT_TRUE(gradcheck([](const V& v) { return add(v[0], v[1]); }, {a, b})) << "add " << sa.str() << sb.str();
    EXPECT_TRUE(gradcheck([](const V& v) { return sub(v[0], v[1]); }, {a, b})) << "sub " << sa.str() << sb.str();
    EXPECT_TRUE(gradcheck([](const V& v) { return mul(v[0], v[1]); }, {a, b})) << "mul " << sa.str() << sb.str();
    EXPECT_TRUE(gradcheck([](const V& v) { return div(v[0], v[1]); }, {a, b})) << "div " << sa.str() << sb.str();
  }
}

TEST(OpsElementwise, BroadcastValues) {
  Tensor a = from_vector({1, 2, 3, 4, 5, 6}, {2, 3});
  Tensor b = from_vector({10, 20}, {2, 1});
  EXPECT_EQ(add(a, b).to_vector(), (std::vector<float>{11, 12, 13, 24, 25, 26}));
  Tensor c = from_vector({1, 0, -1});
  EXPECT_EQ(mul(a, c).to_vector(), (std::vector<float>{1, 0, -3, 4, 0, -6}));
  EXPECT_EQ(add(b, from_vector({1, 2, 3}, {1, 3})).shape(), (Shape{2, 3}));
  EXPECT_EQ((2.f - a).to_vector(), (std::vector<float>{1, 0, -1, -2, -3, -4}));
  EXPECT_EQ((6.f / from_vector({1, 2, 3})).to_vector(), (std::vector<float>{6, 3, 2}));
}

TEST(OpsElementwise, ScalarAndUnaryGradients) {
  Tensor x = rnd({3, 5, 7}, 11);
  Tensor pos = rnd({3, 5, 7}, 12, 0.5f, 3.f);
  EXPECT_TRUE(gradcheck([](const V& v) { return add(v[0], 1.5f); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return sub(v[0], 1.5f); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return 1.5f - v[0]; }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return mul(v[0], -2.5f); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return div(v[0], 3.f); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return 2.f / v[0]; }, {pos}));
  EXPECT_TRUE(gradcheck([](const V& v) { return neg(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return exp(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return log(v[0]); }, {pos}));
  EXPECT_TRUE(gradcheck([](const V& v) { return sqrt(v[0]); }, {pos}));
  EXPECT_TRUE(gradcheck([](const V& v) { return pow(v[0], 2.5f); }, {pos}));
  EXPECT_TRUE(gradcheck([](const V& v) { return pow(v[0], 2.f); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return abs(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return sin(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return cos(v[0]); }, {x}));
  EXPECT_NEAR(sin(from_vector({0.5f})).item(), std::sin(0.5), 1e-7);
  EXPECT_NEAR(cos(from_vector({0.5f})).item(), std::cos(0.5), 1e-7);
  EXPECT_TRUE(gradcheck([](const V& v) { return clamp(v[0], -1.f, 0.5f); }, {x}));
}

TEST(OpsElementwise, ActivationGradients) {
  Tensor x = rnd({3, 5, 7}, 21, -4.f, 4.f);
  EXPECT_TRUE(gradcheck([](const V& v) { return relu(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return gelu(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return mish(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return silu(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return sigmoid(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return tanh(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return softplus(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return softplus(v[0], 2.f, 3.f); }, {x}));
}

TEST(OpsElementwise, ActivationValuesMatchClosedForms) {
  Tensor x = from_vector({-3.f, -1.f, 0.f, 0.5f, 1.f, 25.f});
  const auto xs = x.to_vector();
  const auto g = gelu(x).to_vector(), m = mish(x).to_vector(), s = silu(x).to_vector();
  const auto sg = sigmoid(x).to_vector(), th = tanh(x).to_vector(), sp = softplus(x).to_vector();
  const auto r = relu(x).to_vector();
  for (size_t i = 0; i < xs.size(); ++i) {
    const double v = xs[i];
    const double spv = v > 20 ? v : std::log1p(std::exp(v));
    EXPECT_NEAR(g[i], 0.5 * v * (1 + std::erf(v / std::sqrt(2.0))), 1e-5 * (1 + std::fabs(v)));
    EXPECT_NEAR(m[i], v * std::tanh(spv), 1e-5 * (1 + std::fabs(v)));
    EXPECT_NEAR(s[i], v / (1 + std::exp(-v)), 1e-5 * (1 + std::fabs(v)));
    EXPECT_NEAR(sg[i], 1 / (1 + std::exp(-v)), 1e-6);
    EXPECT_NEAR(th[i], std::tanh(v), 1e-6);
    EXPECT_NEAR(sp[i], spv, 1e-5 * (1 + std::fabs(v)));
    EXPECT_EQ(r[i], v > 0 ? float(v) : 0.f);
  }
  EXPECT_NEAR(gelu(from_vector({1.f})).item(), 0.8413447f, 1e-6);  // PyTorch's value
}

// The vectorised activations over a dense grid and at extremes, forward and derivative, against
// double-precision closed forms (tolerance 1e-5 * (1 + |x|): a few float ulp of the outputs).
TEST(OpsElementwise, VectorisedActivationsOverADenseGrid) {
  std::vector<float> xs;
  for (int i = 0; i <= 4000; ++i) xs.push_back(-15.f + 30.f * i / 4000);
  for (float v : {-100.f, -50.f, -30.f, 30.f, 50.f, 100.f}) xs.push_back(v);
  const int64_t n = static_cast<int64_t>(xs.size());
  struct Case {
    const char* name;
    Tensor (*op)(const Tensor&);
    double (*f)(double);
    double (*df)(double);
  };
  const Case cases[] = {
      {"gelu", gelu, [](double v) { return 0.5 * v * (1 + std::erf(v / std::sqrt(2.0))); },
       [](double v) { return 0.5 * (1 + std::erf(v / std::sqrt(2.0))) + v * std::exp(-v * v / 2) / std::sqrt(2 * M_PI); }},
      {"mish", mish, [](double v) { return v * std::tanh(std::log1p(std::exp(v))); },
       [](double v) {
         const double t = std::tanh(std::log1p(std::exp(v)));
         return t + v * (1 - t * t) / (1 + std::exp(-v));
       }},
      {"silu", silu, [](double v) { return v / (1 + std::exp(-v)); },
       [](double v) {
         const double s = 1 / (1 + std::exp(-v));
         return s * (1 + v * (1 - s));
       }},
      {"sigmoid", sigmoid, [](double v) { return 1 / (1 + std::exp(-v)); },
       [](double v) {
         const double s = 1 / (1 + std::exp(-v));
         return s * (1 - s);
       }},
      {"tanh", tanh, [](double v) { return std::tanh(v); },
       [](double v) { return 1 - std::tanh(v) * std::tanh(v); }},
  };
  for (const Case& c : cases) {
    Tensor x = from_vector(xs).set_requires_grad();
    Tensor y = c.op(x);
    y.backward(ones({n}));
    for (int64_t i = 0; i < n; ++i) {
      const double v = xs[i];
      ASSERT_NEAR(y.data()[i], c.f(v), 1e-5 * (1 + std::fabs(v))) << c.name << " at " << v;
      ASSERT_NEAR(x.grad().data()[i], c.df(v), 1e-5 * (1 + std::fabs(v))) << c.name << "' at " << v;
    }
  }
  Tensor e = exp(from_vector({-100.f, 0.f, 1.f, 80.f}));
  EXPECT_NEAR(e.at({0}), 0.f, 1e-40);  // exp(-100) = 3.7e-44, a float denormal
  EXPECT_EQ(e.at({1}), 1.f);
  EXPECT_NEAR(e.at({2}), std::exp(1.0), 1e-6);
  EXPECT_NEAR(e.at({3}) / std::exp(80.0), 1.0, 1e-6);
}

TEST(OpsElementwise, ErrorsNameOpAndShapes) {
  try {
    add(zeros({2, 3}), zeros({4, 3}));
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "add: shapes (2,3) and (4,3) are not broadcastable");
  }
  EXPECT_THROW(mul(zeros({0, 3}), zeros({3})), Error);
  try {
    exp(zeros({0, 3}));
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "exp: input is empty (shape (0,3))");
  }
  EXPECT_THROW(relu(Tensor()), Error);
  EXPECT_THROW(clamp(zeros({2}), 1.f, 0.f), Error);
}

TEST(OpsElementwise, OneAndTwoThreadsAgree) {
  // Large enough to cross the parallel grain.
  Tensor a = rnd({64, 1031}, 31), b = rnd({1031}, 32, 0.5f, 2.f);
  auto run = [&] {
    Tensor x = a.detach().set_requires_grad();
    Tensor y = mish(div(mul(x, b), add(x, 3.f)));
    Tensor z = add(y, broadcast_to(b, y.shape()));
    sum(mul(z, z)).backward();
    return std::make_pair(z.to_vector(), x.grad().to_vector());
  };
  set_num_threads(1);
  const auto one = run();
  set_num_threads(2);
  const auto two = run();
  set_num_threads(0);
  EXPECT_EQ(one.first, two.first);
  EXPECT_EQ(one.second, two.second);
}
