// Generator: reproducible streams and the moments of its distributions.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "ipress/base/rng.h"

using ipress::Generator;

TEST(Generator, SameSeedSameStream) {
  Generator a(42), b(42), c(43);
  bool differs = false;
  for (int i = 0; i < 100; ++i) {
    const uint64_t x = a.next_u64();
    EXPECT_EQ(x, b.next_u64());
    differs |= (x != c.next_u64());
  }
  EXPECT_TRUE(differs);
}

TEST(Generator, UniformMomentsAndRange) {
  Generator g(1);
  const int n = 200000;
  double sum = 0, sum2 = 0;
  for (int i = 0; i < n; ++i) {
    const double u = g.uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    sum += u;
    sum2 += u * u;
  }
  const double mean = sum / n, var = sum2 / n - mean * mean;
  EXPECT_NEAR(mean, 0.5, 0.005);        // sd of the mean = 0.29/sqrt(n) = 6.5e-4
  EXPECT_NEAR(var, 1.0 / 12.0, 0.002);
}

TEST(Generator, NormalMoments) {
  Generator g(7);
  const int n = 200000;
  double sum = 0, sum2 = 0, sum4 = 0;
  for (int i = 0; i < n; ++i) {
    const double x = g.normal();
    sum += x;
    sum2 += x * x;
    sum4 += x * x * x * x;
  }
  EXPECT_NEAR(sum / n, 0.0, 0.01);
  EXPECT_NEAR(sum2 / n, 1.0, 0.02);
  EXPECT_NEAR(sum4 / n, 3.0, 0.1);  // kurtosis of a Gaussian
}

TEST(Generator, UniformIntCoversRangeEvenly) {
  Generator g(3);
  std::vector<int> counts(7, 0);
  for (int i = 0; i < 70000; ++i) counts[g.uniform_int(7)]++;
  for (int c : counts) EXPECT_NEAR(c, 10000, 500);
  EXPECT_THROW(g.uniform_int(0), std::runtime_error);
}

TEST(Generator, DerivedStreamsAreIndependentOfRequestOrder) {
  Generator a = Generator::derive(5, 2);
  Generator b = Generator::derive(5, 2);
  Generator c = Generator::derive(5, 3);
  EXPECT_EQ(a.next_u64(), b.next_u64());
  EXPECT_NE(Generator::derive(5, 2).next_u64(), c.next_u64());
}
