// diffusion/normalizer.h against DP's LinearNormalizer closed forms: min -> -1, max -> 1,
// constant features (range < 1e-4) -> 0 with scale 1, round trip to 1e-6 relative, safetensors
// round trip, errors.
#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/diffusion/normalizer.h"

using namespace ipress;
using diffusion::LinearNormalizer;

TEST(Normalizer, LimitsModeClosedForm) {
  // 3 rows x 3 features: [0..4], [-2..-1], constant 7 (+ 5e-5 jitter, below range_eps)
  const std::vector<float> d = {0.f, -1.f, 7.f, 4.f, -2.f, 7.00005f, 1.f, -1.5f, 7.f};
  LinearNormalizer n = LinearNormalizer::fit(d.data(), 3, 3);
  EXPECT_FLOAT_EQ(n.scale()[0], 0.5f);
  EXPECT_FLOAT_EQ(n.offset()[0], -1.f);
  EXPECT_FLOAT_EQ(n.scale()[1], 2.f);
  EXPECT_FLOAT_EQ(n.offset()[1], 3.f);
  EXPECT_FLOAT_EQ(n.scale()[2], 1.f);
  EXPECT_FLOAT_EQ(n.offset()[2], -7.f);
  Tensor y = n.normalize(from_vector(d, {3, 3}));
  EXPECT_FLOAT_EQ(y.at({0, 0}), -1.f);
  EXPECT_FLOAT_EQ(y.at({1, 0}), 1.f);
  EXPECT_FLOAT_EQ(y.at({2, 0}), -0.5f);
  EXPECT_FLOAT_EQ(y.at({1, 1}), -1.f);
  EXPECT_FLOAT_EQ(y.at({0, 1}), 1.f);
  EXPECT_NEAR(y.at({0, 2}), 0.f, 1e-6);
  Tensor back = n.unnormalize(y);
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(back.data()[i], d[i], 1e-6 * (1 + std::fabs(d[i])));
}

TEST(Normalizer, SaveLoadAndErrors) {
  const std::vector<float> d = {1.f, 2.f, 3.f, 5.f};
  LinearNormalizer n = LinearNormalizer::fit(d.data(), 2, 2);
  io::SafetensorsFile f;
  n.save(f, "normalizer.action");
  LinearNormalizer m = LinearNormalizer::load(f, "normalizer.action");
  EXPECT_EQ(m.scale(), n.scale());
  EXPECT_EQ(m.offset(), n.offset());
  EXPECT_EQ(m.input_max(), n.input_max());
  EXPECT_THROW(LinearNormalizer::load(f, "normalizer.obs"), Error);
  EXPECT_THROW(n.normalize(zeros({2, 3})), Error);
  EXPECT_THROW(LinearNormalizer::fit(d.data(), 0, 2), Error);
  EXPECT_THROW(LinearNormalizer({1.f}, {1.f, 2.f}), Error);
  EXPECT_THROW(LinearNormalizer().save(f, "x"), Error);
}
