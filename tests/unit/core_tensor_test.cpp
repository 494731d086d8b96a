// Tensor: shapes, factories, shared storage, copies and misuse messages.
#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/core/tensor.h"

using namespace ipress;

// Expect statement to throw ipress::Error whose message contains `text`.
#define EXPECT_ERROR_CONTAINS(statement, text)                                   \
  do {                                                                           \
    try {                                                                        \
      statement;                                                                 \
      ADD_FAILURE() << "no ipress::Error thrown by " #statement;                 \
    } catch (const ipress::Error& e) {                                           \
      EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what(); \
    }                                                                            \
  } while (0)

TEST(Shape, BasicsAndString) {
  Shape s{2, 3, 4};
  EXPECT_EQ(s.size(), 3);
  EXPECT_EQ(s.numel(), 24);
  EXPECT_EQ(s.str(), "(2,3,4)");
  EXPECT_EQ(Shape{}.numel(), 1);
  EXPECT_EQ(Shape{}.str(), "()");
  EXPECT_EQ(Shape(std::vector<int64_t>{2, 3, 4}), s);
  EXPECT_NE((Shape{2, 3}), s);
  EXPECT_ERROR_CONTAINS((Shape{1, 2, 3, 4, 5, 6, 7}), "more than 6 dims");
}

TEST(Tensor, FactoriesAndAccessors) {
  Tensor z = zeros({2, 3});
  EXPECT_TRUE(z.defined());
  EXPECT_EQ(z.numel(), 6);
  EXPECT_EQ(z.ndim(), 2);
  EXPECT_EQ(z.dim(-1), 3);
  EXPECT_EQ(z.dim(0), 2);
  for (float v : z.to_vector()) EXPECT_EQ(v, 0.f);
  for (float v : ones({4}).to_vector()) EXPECT_EQ(v, 1.f);
  for (float v : full({2, 2}, 2.5f).to_vector()) EXPECT_EQ(v, 2.5f);
  Tensor f = from_vector({1, 2, 3, 4, 5, 6}, {2, 3});
  EXPECT_EQ(f.at({1, 0}), 4.f);
  EXPECT_EQ(f.at({0, 2}), 3.f);
  EXPECT_EQ(scalar_tensor(7.f).item(), 7.f);
  Tensor a = arange(5);
  EXPECT_EQ(a.to_vector(), (std::vector<float>{0, 1, 2, 3, 4}));
  Tensor b = arange(1.f, 2.f, 0.25f);
  EXPECT_EQ(b.to_vector(), (std::vector<float>{1.f, 1.25f, 1.5f, 1.75f}));
  EXPECT_EQ(zeros({0, 3}).numel(), 0);
  // Storage is 64-byte aligned.
  EXPECT_EQ(reinterpret_cast<uintptr_t>(empty({37}).data()) % 64, 0u);
}

TEST(Tensor, RandomFactoriesAreSeeded) {
  Generator g1(5), g2(5);
  Tensor a = randn({100}, g1), b = randn({100}, g2);
  EXPECT_EQ(a.to_vector(), b.to_vector());
  Generator g3(9);
  Tensor u = uniform({1000}, -2.f, 3.f, g3);
  double mean = 0;
  for (float v : u.to_vector()) {
    EXPECT_GE(v, -2.f);
    EXPECT_LT(v, 3.f);
    mean += v / 1000.0;
  }
  EXPECT_NEAR(mean, 0.5, 0.15);  // uniform(-2,3) mean 0.5, sd of the mean 1.44/sqrt(1000)
}

TEST(Tensor, CopiesShareStorageCloneDoesNot) {
  Tensor a = zeros({3});
  Tensor b = a;  // shares
  b.data()[1] = 5.f;
  EXPECT_EQ(a.at({1}), 5.f);
  EXPECT_TRUE(a.is_same(b));
  Tensor c = a.clone();
  c.data()[1] = 7.f;
  EXPECT_EQ(a.at({1}), 5.f);
  EXPECT_FALSE(c.shares_storage(a));
  Tensor d = a.detach();
  EXPECT_TRUE(d.shares_storage(a));
  EXPECT_FALSE(d.is_same(a));
  Tensor e = zeros({3});
  e.copy_(from_vector({1, 2, 3}));
  EXPECT_EQ(e.to_vector(), (std::vector<float>{1, 2, 3}));
  e.fill_(-1.f);
  EXPECT_EQ(e.to_vector(), (std::vector<float>{-1, -1, -1}));
}

TEST(Tensor, MisuseThrowsNamingShapes) {
  Tensor undefined;
  EXPECT_FALSE(undefined.defined());
  EXPECT_ERROR_CONTAINS(undefined.numel(), "numel: tensor is undefined");
  EXPECT_ERROR_CONTAINS(zeros({2, 3}).item(), "item: tensor has shape (2,3)");
  EXPECT_ERROR_CONTAINS(zeros({2, 3}).dim(2), "dim: index 2 out of range for shape (2,3)");
  EXPECT_ERROR_CONTAINS(from_vector({1, 2, 3}, {2, 2}), "3 values for shape (2,2)");
  EXPECT_ERROR_CONTAINS(zeros({2}).copy_(zeros({3})), "copy_: destination shape (2) and source shape (3)");
  EXPECT_ERROR_CONTAINS(zeros({2, -1}), "negative extent");
  EXPECT_ERROR_CONTAINS(zeros({2, 2}).at({2, 0}), "out of range");
}
