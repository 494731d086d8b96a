// Shape ops: values, views sharing storage, gradients, errors.
#include <gtest/gtest.h>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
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
}  // namespace

// Shape ops are exact (pure data movement), so gradients match to float rounding of the
// weighted-sum difference: atol 1e-3, rtol 1e-2 (defaults) is loose for them.
TEST(OpsShape, ReshapeFamilySharesStorage) {
  Tensor x = rnd({3, 5, 7}, 1);
  Tensor r = reshape(x, {5, -1});
  EXPECT_EQ(r.shape(), (Shape{5, 21}));
  EXPECT_TRUE(r.shares_storage(x));
  EXPECT_EQ(flatten(x, 1).shape(), (Shape{3, 35}));
  EXPECT_EQ(flatten(x).shape(), (Shape{105}));
  EXPECT_EQ(unsqueeze(x, -1).shape(), (Shape{3, 5, 7, 1}));
  EXPECT_EQ(unsqueeze(x, 0).shape(), (Shape{1, 3, 5, 7}));
  EXPECT_EQ(squeeze(unsqueeze(x, 1), 1).shape(), x.shape());
  EXPECT_TRUE(gradcheck([](const V& v) { return reshape(v[0], {7, 15}); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return flatten(unsqueeze(v[0], 1), 2); }, {x}));
}

TEST(OpsShape, PermuteAndTranspose) {
  Tensor x = from_vector({0, 1, 2, 3, 4, 5}, {2, 3});
  EXPECT_EQ(transpose(x, 0, 1).to_vector(), (std::vector<float>{0, 3, 1, 4, 2, 5}));
  Tensor y = rnd({2, 3, 4, 5}, 2);
  Tensor p = permute(y, {2, 0, 3, 1});
  ASSERT_EQ(p.shape(), (Shape{4, 2, 5, 3}));
  EXPECT_EQ(p.at({3, 1, 4, 2}), y.at({1, 2, 3, 4}));
  EXPECT_EQ(p.at({0, 0, 1, 2}), y.at({0, 2, 0, 1}));
  EXPECT_TRUE(gradcheck([](const V& v) { return permute(v[0], {2, 0, 3, 1}); }, {y}));
  EXPECT_TRUE(gradcheck([](const V& v) { return transpose(v[0], -1, 1); }, {y}));
}

TEST(OpsShape, BroadcastTo) {
  Tensor b = from_vector({1, 2, 3}, {3, 1});
  Tensor e = broadcast_to(b, {2, 3, 4});
  EXPECT_EQ(e.shape(), (Shape{2, 3, 4}));
  EXPECT_EQ(e.at({1, 2, 3}), 3.f);
  EXPECT_EQ(e.at({0, 1, 0}), 2.f);
  EXPECT_TRUE(gradcheck([](const V& v) { return broadcast_to(v[0], {2, 3, 5}); }, {rnd({3, 1}, 3)}));
  EXPECT_THROW(broadcast_to(zeros({3, 2}), {3, 4}), Error);
}

TEST(OpsShape, ConcatStackSliceNarrow) {
  Tensor a = from_vector({1, 2, 3, 4}, {2, 2});
  Tensor b = from_vector({5, 6}, {2, 1});
  EXPECT_EQ(concat({a, b}, 1).to_vector(), (std::vector<float>{1, 2, 5, 3, 4, 6}));
  EXPECT_EQ(concat({a, a}, 0).shape(), (Shape{4, 2}));
  EXPECT_EQ(stack({a, a, a}, 1).shape(), (Shape{2, 3, 2}));
  Tensor x = rnd({3, 5, 7}, 4);
  Tensor s = slice(x, 1, 1, 4);
  ASSERT_EQ(s.shape(), (Shape{3, 3, 7}));
  EXPECT_EQ(s.at({2, 0, 6}), x.at({2, 1, 6}));
  EXPECT_EQ(slice(x, -1, -3, 100).shape(), (Shape{3, 5, 3}));
  EXPECT_EQ(narrow(x, 0, 1, 2).at({0, 4, 4}), x.at({1, 4, 4}));
  Tensor c = rnd({3, 2, 7}, 5), d = rnd({3, 1, 7}, 6);
  EXPECT_TRUE(gradcheck([](const V& v) { return concat({v[0], v[1], v[2]}, 1); }, {x, c, d}));
  EXPECT_TRUE(gradcheck([](const V& v) { return stack({v[0], v[1]}, 0); }, {x, rnd({3, 5, 7}, 7)}));
  EXPECT_TRUE(gradcheck([](const V& v) { return slice(v[0], 2, 2, 6); }, {x}));
  EXPECT_TRUE(gradcheck([](const V& v) { return narrow(v[0], 0, 1, 1); }, {x}));
}

TEST(OpsShape, Errors) {
  EXPECT_THROW(reshape(zeros({2, 3}), {4, 2}), Error);
  EXPECT_THROW(reshape(zeros({2, 3}), {-1, -1}), Error);
  EXPECT_THROW(squeeze(zeros({2, 3}), 0), Error);
  EXPECT_THROW(permute(zeros({2, 3}), {0, 0}), Error);
  EXPECT_THROW(concat({zeros({2, 3}), zeros({3, 3})}, 1), Error);
  EXPECT_THROW(slice(zeros({2, 3}), 1, 2, 2), Error);
  EXPECT_THROW(narrow(zeros({2, 3}), 1, 2, 2), Error);
  try {
    transpose(zeros({2, 3}), 0, 2);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "transpose: dim 2 out of range for shape (2,3)");
  }
}

TEST(OpsShape, OneAndTwoThreadsAgree) {
  Tensor x = rnd({8, 33, 257}, 8), b = rnd({33, 1}, 9);
  set_num_threads(1);
  const auto p1 = permute(x, {2, 0, 1}).to_vector();
  const auto e1 = broadcast_to(b, {8, 33, 257}).to_vector();
  set_num_threads(2);
  const auto p2 = permute(x, {2, 0, 1}).to_vector();
  const auto e2 = broadcast_to(b, {8, 33, 257}).to_vector();
  set_num_threads(0);
  EXPECT_EQ(p1, p2);
  EXPECT_EQ(e1, e2);
}
