// vision/color.h closed forms and the jitter's contract: factor-1 adjustments and hue 0 are the
// identity (to 1e-6), grey pixels keep their value under hue (and move by torchvision's
// 0.9999 grey-weight sum under saturation and contrast), brightness is a
// clamped scale, hue +0.5 twice returns the image, jitter is per image (different images get
// different factors), deterministic per seed, stays in [0,1]; bad arguments throw.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <vector>

#include "ipress/base/error.h"
#include "ipress/base/threads.h"
#include "ipress/core/ops.h"
#include "ipress/vision/color.h"

using namespace ipress;

namespace {

float max_abs_diff(const Tensor& a, const Tensor& b) {
  float m = 0.f;
  for (int64_t i = 0; i < a.numel(); ++i) m = std::max(m, std::fabs(a.data()[i] - b.data()[i]));
  return m;
}

// adjust_hue's per-pixel form (torchvision's _rgb2hsv / _hsv2rgb with branches, fmod and the
// sector table), built with the library's flags: the library's 16-pixel form must give its bits.
void hue_reference(const float* p, float* o, int64_t hw, float hue) {
  auto clamp01 = [](float v) { return std::min(1.f, std::max(0.f, v)); };
  for (int64_t i = 0; i < hw; ++i) {
    const float r = p[i], g = p[hw + i], b = p[2 * hw + i];
    const float maxc = std::max(r, std::max(g, b)), minc = std::min(r, std::min(g, b));
    const bool eqc = maxc == minc;
    const float cr = maxc - minc;
    const float s = cr / (eqc ? 1.f : maxc);
    const float div = eqc ? 1.f : cr;
    const float rc = (maxc - r) / div, gc = (maxc - g) / div, bc = (maxc - b) / div;
    float h;
    if (maxc == r) h = bc - gc;
    else if (maxc == g) h = 2.f + rc - bc;
    else h = 4.f + gc - rc;
    h = std::fmod(h / 6.f + 1.f, 1.f);
    h = h + hue;
    h = h - std::floor(h);
    if (h >= 1.f) h = 0.f;
    const float v = maxc;
    const float fi = std::floor(h * 6.f);
    const float fr = h * 6.f - fi;
    int k = int(fi) % 6;
    if (k < 0) k += 6;
    const float pp = clamp01(v * (1.f - s)), q = clamp01(v * (1.f - s * fr)), t = clamp01(v * (1.f - s * (1.f - fr)));
    const std::array<std::array<float, 3>, 6> table = {{{v, t, pp}, {q, v, pp}, {pp, v, t}, {pp, q, v}, {t, pp, v}, {v, pp, q}}};
    o[i] = table[k][0];
    o[hw + i] = table[k][1];
    o[2 * hw + i] = table[k][2];
  }
}

}  // namespace

// Random pixels, every way two or three channels can tie for the maximum, grey, black, white and
// tiny values, in an image whose size is not a multiple of 16; hues from -0.5 to 0.5 (and the
// smallest steps around 0): adjust_hue equals hue_reference bit for bit.
TEST(VisionColor, HueGivesTheBitsOfThePerPixelForm) {
  Generator gen(11);
  std::vector<std::array<float, 3>> pixels;
  for (int i = 0; i < 4001; ++i)
    pixels.push_back({float(gen.uniform(0.0, 1.0)), float(gen.uniform(0.0, 1.0)), float(gen.uniform(0.0, 1.0))});
  for (float a : {0.f, 1e-30f, 0.25f, 0.5f, 1.f})
    for (float c : {0.f, 0.1f, 0.75f, 1.f}) {
      pixels.push_back({a, a, c});
      pixels.push_back({a, c, a});
      pixels.push_back({c, a, a});
      pixels.push_back({a, a, a});
      pixels.push_back({a, c, 1.f - a});
    }
  const int64_t hw = int64_t(pixels.size());
  Tensor img = zeros({3, 1, hw});
  for (int64_t i = 0; i < hw; ++i)
    for (int c = 0; c < 3; ++c) img.data()[c * hw + i] = pixels[size_t(i)][size_t(c)];
  for (float hue : {-0.5f, -0.3f, -1e-7f, 0.f, 1e-7f, 0.08f, 0.25f, 0.5f}) {
    const Tensor got = vision::adjust_hue(img, hue);
    std::vector<float> ref(size_t(3 * hw));
    hue_reference(img.data(), ref.data(), hw, hue);
    int64_t differ = 0;
    for (int64_t i = 0; i < 3 * hw; ++i) differ += std::memcmp(&got.data()[i], &ref[size_t(i)], sizeof(float)) != 0;
    EXPECT_EQ(differ, 0) << "hue " << hue;
  }
}

TEST(VisionColor, IdentitiesAndClosedForms) {
  Generator gen(2);
  Tensor img = uniform({2, 3, 5, 6}, 0.f, 1.f, gen);
  EXPECT_LT(max_abs_diff(vision::adjust_brightness(img, 1.f), img), 1e-7f);
  EXPECT_LT(max_abs_diff(vision::adjust_contrast(img, 1.f), img), 1e-7f);
  EXPECT_LT(max_abs_diff(vision::adjust_saturation(img, 1.f), img), 1e-7f);
  EXPECT_LT(max_abs_diff(vision::adjust_sharpness(img, 1.f), img), 1e-7f);
  EXPECT_LT(max_abs_diff(vision::adjust_hue(img, 0.f), img), 1e-6f);
  EXPECT_LT(max_abs_diff(vision::adjust_hue(vision::adjust_hue(img, 0.5f), 0.5f), img), 1e-5f);
  Tensor b = vision::adjust_brightness(img, 1.5f);
  for (int64_t i = 0; i < img.numel(); ++i) EXPECT_FLOAT_EQ(b.data()[i], std::min(1.f, 1.5f * img.data()[i]));
  Tensor grey = full({3, 2, 2}, 0.3f);
  // torchvision's grey weights sum to 0.9999, so grey pixels move by f*v + (1-f)*0.9999 v
  const float g = 0.9999f * 0.3f;
  EXPECT_LT(max_abs_diff(vision::adjust_saturation(grey, 1.7f), full({3, 2, 2}, 1.7f * 0.3f - 0.7f * g)), 1e-6f);
  EXPECT_LT(max_abs_diff(vision::adjust_contrast(grey, 0.2f), full({3, 2, 2}, 0.2f * 0.3f + 0.8f * g)), 1e-6f);
  EXPECT_LT(max_abs_diff(vision::adjust_hue(grey, 0.3f), grey), 1e-6f);
}

TEST(VisionColor, JitterPerImageDeterministicInRange) {
  Generator gen(3);
  Tensor one = uniform({1, 3, 4, 4}, 0.f, 1.f, gen);
  std::vector<float> twice = one.to_vector();
  twice.insert(twice.end(), twice.begin(), twice.end());
  Tensor pair = from_vector(twice, {2, 3, 4, 4});
  vision::ColorJitterOptions o{0.3f, 0.4f, 0.5f, 0.1f};
  Generator g1(7), g2(7);
  Tensor a = vision::color_jitter(pair, o, g1);
  Tensor b = vision::color_jitter(pair, o, g2);
  EXPECT_EQ(a.to_vector(), b.to_vector());
  float diff = 0.f;
  for (int64_t i = 0; i < 48; ++i) diff = std::max(diff, std::fabs(a.data()[i] - a.data()[48 + i]));
  EXPECT_GT(diff, 1e-3f);  // the two copies got different factors
  for (float v : a.to_vector()) {
    EXPECT_GE(v, 0.f);
    EXPECT_LE(v, 1.f);
  }
  Generator g3(1);
  EXPECT_EQ(vision::color_jitter(pair, {}, g3).to_vector(), pair.to_vector());  // all strengths 0
}

// Sharpness in the jitter: with only the sharpness strength set, image i equals
// adjust_sharpness(image i, f) for the factor f drawn from the same stream (uniform in
// [max(0, 1 - s), 1 + s] after the four-way order shuffle), and the result is the same for 1 and 2
// threads (draws happen before the parallel loop). Policy magnitudes are the stated ones.
TEST(VisionColor, JitterSharpnessAndThreadIndependence) {
  Generator gen(5);
  Tensor imgs = uniform({3, 3, 6, 7}, 0.f, 1.f, gen);
  vision::ColorJitterOptions o;
  o.sharpness = 0.5f;
  Generator g1(9), ref(9);
  const Tensor out = vision::color_jitter(imgs, o, g1);
  for (int64_t i = 0; i < 3; ++i) {
    for (int k = 3; k > 0; --k) ref.uniform_int(uint64_t(k + 1));  // the order shuffle
    const float f = float(ref.uniform(0.5, 1.5));
    const Tensor want = vision::adjust_sharpness(slice(imgs, 0, i, i + 1), f);
    EXPECT_LT(max_abs_diff(slice(out, 0, i, i + 1), want), 1e-7f) << "image " << i;
  }
  const vision::ColorJitterOptions p = vision::policy_color_jitter();
  EXPECT_EQ(p.brightness, 0.3f);
  EXPECT_EQ(p.contrast, 0.4f);
  EXPECT_EQ(p.saturation, 0.5f);
  EXPECT_EQ(p.hue, 0.08f);
  EXPECT_EQ(p.sharpness, 0.5f);
  Tensor big = uniform({6, 3, 12, 16}, 0.f, 1.f, gen);
  set_num_threads(1);
  Generator ga(4), gb(4);
  const std::vector<float> one = vision::color_jitter(big, p, ga).to_vector();
  set_num_threads(2);
  const std::vector<float> two = vision::color_jitter(big, p, gb).to_vector();
  set_num_threads(0);
  EXPECT_EQ(one, two);
  EXPECT_NE(one, big.to_vector());
}

TEST(VisionColor, Errors) {
  Generator gen(0);
  EXPECT_THROW(vision::adjust_hue(zeros({3, 2, 2}), 0.6f), Error);
  EXPECT_THROW(vision::adjust_brightness(zeros({4, 2, 2}), 1.f), Error);
  EXPECT_THROW(vision::adjust_contrast(zeros({3, 2, 2}), -1.f), Error);
  EXPECT_THROW(vision::color_jitter(zeros({1, 3, 2, 2}), {0.f, 0.f, 0.f, 0.7f}, gen), Error);
  EXPECT_THROW(vision::color_jitter(zeros({1, 3, 2, 2}), {0.f, 0.f, 0.f, 0.f, -1.f}, gen), Error);
}
