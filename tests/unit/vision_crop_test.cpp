// vision/crop.h: crops on an image whose pixel values encode their own coordinates (value =
// 1000 c + 100 y + x), so every output pixel tells where it came from; centre offsets as
// torchvision (round half to even), random offsets in range, independent per image, covering all
// offsets, deterministic for a seed; frames_to_tensor / to_signed_unit closed forms; errors.
#include <gtest/gtest.h>

#include <set>

#include "ipress/base/error.h"
#include "ipress/vision/crop.h"

using namespace ipress;

namespace {

Tensor coded(int64_t n, int64_t h, int64_t w) {
  Tensor t = empty({n, 3, h, w});
  for (int64_t i = 0; i < n; ++i)
    for (int64_t c = 0; c < 3; ++c)
      for (int64_t y = 0; y < h; ++y)
        for (int64_t x = 0; x < w; ++x) t.data()[((i * 3 + c) * h + y) * w + x] = float(1000 * c + 100 * y + x);
  return t;
}

}  // namespace

TEST(VisionCrop, CenterCropOffsetsAsTorchvision) {
  Tensor img = coded(2, 10, 9);
  Tensor c = vision::center_crop(img, 6, 4);  // (10-6)/2 = 2, (9-4)/2 = 2.5 -> 2 (half to even)
  ASSERT_EQ(c.shape(), Shape({2, 3, 6, 4}));
  EXPECT_FLOAT_EQ(c.at({1, 2, 0, 0}), 2000 + 200 + 2);
  EXPECT_FLOAT_EQ(c.at({0, 0, 5, 3}), 700 + 5);
  Tensor d = vision::center_crop(img, 7, 6);  // 1.5 -> 2, 1.5 -> 2
  EXPECT_FLOAT_EQ(d.at({0, 0, 0, 0}), 200 + 2);
}

TEST(VisionCrop, RandomCropIndependentPerImageAndInRange) {
  Tensor img = coded(64, 10, 12);
  Generator gen(5);
  Tensor c = vision::random_crop(img, 8, 9, gen);
  std::set<int64_t> tops, lefts, pairs;
  for (int64_t i = 0; i < 64; ++i) {
    const float v = c.at({i, 1, 0, 0}) - 1000;
    const int64_t top = int64_t(v) / 100, left = int64_t(v) % 100;
    EXPECT_GE(top, 0);
    EXPECT_LE(top, 10 - 8 - 1);  // floor(U * (H - ch)) never reaches H - ch
    EXPECT_LE(left, 12 - 9 - 1);
    tops.insert(top);
    lefts.insert(left);
    pairs.insert(top * 100 + left);
    // the crop is contiguous: the last pixel is offset + (7, 8)
    EXPECT_FLOAT_EQ(c.at({i, 2, 7, 8}), 2000 + 100 * (top + 7) + left + 8);
  }
  EXPECT_EQ(tops.size(), 2u);
  EXPECT_EQ(lefts.size(), 3u);
  EXPECT_EQ(pairs.size(), 6u);  // all offsets appear among 64 independent images
  Generator g1(9), g2(9);
  EXPECT_EQ(vision::random_crop(img, 8, 9, g1).to_vector(), vision::random_crop(img, 8, 9, g2).to_vector());
  Generator g3(1);
  EXPECT_EQ(vision::random_crop(img, 10, 12, g3).to_vector(), img.to_vector());  // full-size crop: offset 0
}

TEST(VisionCrop, FramesAndRange) {
  const std::vector<uint8_t> frames = {0, 255, 51, 102, 204, 1};  // 1 frame, 1x2, RGB
  Tensor t = vision::frames_to_tensor(frames.data(), 1, 1, 2);
  ASSERT_EQ(t.shape(), Shape({1, 3, 1, 2}));
  EXPECT_FLOAT_EQ(t.at({0, 0, 0, 0}), 0.f);
  EXPECT_FLOAT_EQ(t.at({0, 1, 0, 0}), 1.f);
  EXPECT_FLOAT_EQ(t.at({0, 2, 0, 0}), 0.2f);
  EXPECT_FLOAT_EQ(t.at({0, 0, 0, 1}), 0.4f);
  EXPECT_FLOAT_EQ(t.at({0, 1, 0, 1}), 0.8f);
  Tensor s = vision::to_signed_unit(t);
  EXPECT_FLOAT_EQ(s.at({0, 0, 0, 0}), -1.f);
  EXPECT_FLOAT_EQ(s.at({0, 1, 0, 0}), 1.f);
}

TEST(VisionCrop, Errors) {
  Tensor img = coded(1, 4, 4);
  Generator gen(0);
  EXPECT_THROW(vision::center_crop(img, 5, 4), Error);
  EXPECT_THROW(vision::random_crop(img, 0, 4, gen), Error);
  EXPECT_THROW(vision::center_crop(zeros({3, 4, 4}), 2, 2), Error);
  EXPECT_THROW(vision::crop_at(img, {3}, {0}, 2, 2), Error);
}
