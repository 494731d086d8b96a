// Reductions: values against direct loops, gradients, keepdim, errors.
#include <gtest/gtest.h>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/core/ops.h"
#include "support/gradcheck.h"

using namespace ipress;
using ipress::testing::gradcheck;
using V = std::vector<Tensor>;

namespace {
Tensor rnd(const Shape& s, uint64_t seed) {
  Generator g(seed);
  return uniform(s, -2.f, 2.f, g);
}
// Distinct values 0.01 apart in random order, so max has no near-ties within 2h.
Tensor distinct(const Shape& s, uint64_t seed) {
  Generator g(seed);
  const int64_t n = s.numel();
  std::vector<float> v(n);
  for (int64_t i = 0; i < n; ++i) v[i] = 0.01f * (i - n / 2);
  for (int64_t i = n - 1; i > 0; --i) std::swap(v[i], v[g.uniform_int(i + 1)]);
  return from_vector(v, s);
}
}  // namespace

TEST(OpsReduce, ValuesMatchLoops) {
  Tensor x = rnd({3, 5, 7}, 1);
  double total = 0;
  std::vector<double> over1(3 * 7, 0.0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 5; ++j)
      for (int k = 0; k < 7; ++k) {
        total += x.at({i, j, k});
        over1[i * 7 + k] += x.at({i, j, k});
      }
  EXPECT_NEAR(sum(x).item(), total, 1e-4);
  EXPECT_NEAR(mean(x).item(), total / 105, 1e-6);
  Tensor s1 = sum(x, {1});
  ASSERT_EQ(s1.shape(), (Shape{3, 7}));
  for (int i = 0; i < 21; ++i) EXPECT_NEAR(s1.data()[i], over1[i], 1e-5);
  EXPECT_EQ(sum(x, {1}, true).shape(), (Shape{3, 1, 7}));
  EXPECT_EQ(mean(x, {0, -1}).shape(), (Shape{5}));
  EXPECT_NEAR(mean(x, {0, 1, 2}).item(), total / 105, 1e-6);
  Tensor m = max(from_vector({1, 5, 2, 7, 3, 0}, {2, 3}), 1);
  EXPECT_EQ(m.to_vector(), (std::vector<float>{5, 7}));
  EXPECT_EQ(max(from_vector({1, 5, 2, 7, 3, 0}, {2, 3}), 0, true).to_vector(),
            (std::vector<float>{7, 5, 2}));
}

TEST(OpsReduce, Gradients) {
  Tensor x = rnd({3, 5, 7}, 2);
  EXPECT_TRUE(gradcheck([](const V& v) { return sum(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return mean(v[0]); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return sum(v[0], {0, 2}); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return mean(v[0], {1}, true); }, {x}));
  Tensor d = distinct({3, 5, 7}, 3);
  EXPECT_TRUE(gradcheck([](const V& v) { return max(v[0], 1); }, {d}));
  EXPECT_TRUE(gradcheck([](const V& v) { return max(v[0], -1, true); }, {d}));
}

TEST(OpsReduce, Errors) {
  EXPECT_THROW(sum(zeros({2, 3}), {2}), Error);
  EXPECT_THROW(sum(zeros({2, 3}), {1, -1}), Error);
  EXPECT_THROW(mean(zeros({0})), Error);
  EXPECT_THROW(max(zeros({2, 3}), 3), Error);
}
