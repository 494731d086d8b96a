// pad_or_crop, normalise, compute_norm_stats and spec_augment: shapes, closed-form values,
// AST's masking semantics (value 0 before normalisation), seeded determinism and mask statistics.
#include "ipress/audio/ast_input.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "ipress/base/error.h"

namespace ipress::audio {
namespace {

std::vector<float> ramp(int frames, int bins) {
  std::vector<float> x(static_cast<size_t>(frames) * bins);
  for (size_t i = 0; i < x.size(); ++i) x[i] = -10.0f + 0.001f * static_cast<float>(i);
  return x;
}

TEST(AudioAstInput, PadAppendsZeroRowsAndCropKeepsTheFirstFrames) {
  const std::vector<float> x = ramp(5, 4);
  const std::vector<float> padded = pad_or_crop(x, 4, 8);
  ASSERT_EQ(padded.size(), 32u);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(padded[i], x[i]);
  for (int i = 20; i < 32; ++i) EXPECT_EQ(padded[i], 0.0f);
  const std::vector<float> cropped = pad_or_crop(x, 4, 2);
  EXPECT_EQ(cropped, std::vector<float>(x.begin(), x.begin() + 8));
  EXPECT_EQ(pad_or_crop(x, 4, 5), x);
  EXPECT_THROW(pad_or_crop(x, 3, 5), Error);  // 20 values are not frames x 3
  EXPECT_THROW(pad_or_crop(x, 4, 0), Error);
}

TEST(AudioAstInput, NormaliseUsesTwiceTheStd) {
  std::vector<float> x = {0.0f, -4.2677393f, 4.8702555f, -15.942385f};
  normalise(x);
  EXPECT_NEAR(x[0], 0.467032, 1e-6);  // a padded or masked cell
  EXPECT_NEAR(x[1], 0.0, 1e-7);
  EXPECT_NEAR(x[2], 1.0, 1e-6);
  EXPECT_NEAR(x[3], -1.277588, 1e-5);  // the log floor (mel filter 3)
  std::vector<float> y = {1.0f, 3.0f};
  normalise(y, {2.0f, 0.5f});
  EXPECT_FLOAT_EQ(y[0], -1.0f);
  EXPECT_FLOAT_EQ(y[1], 1.0f);
  EXPECT_THROW(normalise(y, {0.0f, 0.0f}), Error);
  EXPECT_THROW(normalise(y, {0.0f, NAN}), Error);
}

TEST(AudioAstInput, NormStatsArePooledMeanAndUnbiasedStd) {
  // Values 1..6 split over two spectrograms: mean 3.5, sample variance 17.5 / 5 = 3.5.
  const NormStats s = compute_norm_stats({{1, 2, 3, 4}, {5, 6}});
  EXPECT_FLOAT_EQ(s.mean, 3.5f);
  EXPECT_FLOAT_EQ(s.std, std::sqrt(3.5f));
  // Normalising with them gives mean 0 and std 1/2.
  std::vector<float> all = {1, 2, 3, 4, 5, 6};
  normalise(all, s);
  const NormStats after = compute_norm_stats({all});
  EXPECT_NEAR(after.mean, 0.0, 1e-6);
  EXPECT_NEAR(after.std, 0.5, 1e-6);
  EXPECT_THROW(compute_norm_stats({{1.0f}}), Error);
  EXPECT_THROW(compute_norm_stats({{2.0f, 2.0f, 2.0f}}), Error);
}

TEST(AudioAstInput, SpecAugmentMasksOneBandAndOneSpanWithZero) {
  const int frames = 298, bins = 128;
  const std::vector<float> x = ramp(frames, bins);
  Generator g(42);
  std::vector<float> y = x;
  const SpecAugmentMasks m = spec_augment(y, bins, 48, 192, g);
  EXPECT_LE(0, m.freq_begin);
  EXPECT_LE(m.freq_begin, m.freq_end);
  EXPECT_LT(m.freq_end - m.freq_begin, 48);
  EXPECT_LE(m.freq_end, bins);
  EXPECT_LT(m.time_end - m.time_begin, 192);
  EXPECT_LE(m.time_end, frames);
  for (int t = 0; t < frames; ++t) {
    for (int b = 0; b < bins; ++b) {
      const bool masked = (t >= m.time_begin && t < m.time_end) || (b >= m.freq_begin && b < m.freq_end);
      EXPECT_EQ(y[t * bins + b], masked ? 0.0f : x[t * bins + b]) << t << ", " << b;
    }
  }
  // Same seed, same masks.
  Generator g2(42);
  std::vector<float> z = x;
  spec_augment(z, bins, 48, 192, g2);
  EXPECT_EQ(y, z);
  // A zero parameter disables that mask.
  std::vector<float> w = x;
  const SpecAugmentMasks none = spec_augment(w, bins, 0, 0, g);
  EXPECT_EQ(none.freq_end - none.freq_begin, 0);
  EXPECT_EQ(none.time_end - none.time_begin, 0);
  EXPECT_EQ(w, x);
  EXPECT_THROW(spec_augment(w, bins, -1, 0, g), Error);
}

TEST(AudioAstInput, SpecAugmentWidthsAreUniformBelowTheParameter) {
  // width = floor(U * F): each of 0..F-1 equally likely, mean (F - 1) / 2. 20000 draws of F = 10:
  // each frequency 0.1 +- 3 sigma (sigma = sqrt(0.09 / 20000) = 0.0021), mean 4.5 +- 0.07.
  Generator g(3);
  std::vector<float> x(20 * 16, 1.0f);
  std::vector<int> counts(10, 0);
  double sum = 0;
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    std::vector<float> y = x;
    const SpecAugmentMasks m = spec_augment(y, 16, 10, 0, g);
    const int width = m.freq_end - m.freq_begin;
    ASSERT_GE(width, 0);
    ASSERT_LT(width, 10);
    ++counts[width];
    sum += width;
    EXPECT_LE(m.freq_end, 16);
  }
  for (int c : counts) EXPECT_NEAR(c / static_cast<double>(n), 0.1, 3 * 0.0021 * 1.5);
  EXPECT_NEAR(sum / n, 4.5, 0.07);
}

}  // namespace
}  // namespace ipress::audio
