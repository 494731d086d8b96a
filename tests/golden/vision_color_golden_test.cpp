// vision/color.h against torchvision 0.14 transforms.functional (fixtures from
// scripts/golden/diffusion.py) on a 3x7x9 float image with a grey, a pure red and a cyan-ish
// pixel: |ours - torchvision| <= 2e-6 + 1e-5 |ref| (float32; contrast's mean is summed in a
// different order, hue goes through HSV and back).
#include <gtest/gtest.h>

#include "ipress/vision/color.h"
#include "support/golden.h"

using namespace ipress;
using golden::all_close;
using golden::tensor;

TEST(GoldenVisionColor, MatchesTorchvision) {
  const auto f = golden::load_fixture("vision_color.safetensors");
  const Tensor img = tensor(f, "img");
  constexpr double kRtol = 1e-5, kAtol = 2e-6;
  EXPECT_TRUE(all_close(vision::rgb_to_grayscale(img), tensor(f, "grayscale"), kRtol, kAtol));
  for (const char* s : {"0.6", "1.3"}) {
    const float x = std::stof(s);
    EXPECT_TRUE(all_close(vision::adjust_brightness(img, x), tensor(f, std::string("brightness.") + s), kRtol, kAtol)) << s;
    EXPECT_TRUE(all_close(vision::adjust_contrast(img, x), tensor(f, std::string("contrast.") + s), kRtol, kAtol)) << s;
    EXPECT_TRUE(all_close(vision::adjust_saturation(img, x), tensor(f, std::string("saturation.") + s), kRtol, kAtol)) << s;
    EXPECT_TRUE(all_close(vision::adjust_sharpness(img, x), tensor(f, std::string("sharpness.") + s), kRtol, kAtol)) << s;
  }
  for (const char* s : {"-0.3", "0.1", "0.45"})
    EXPECT_TRUE(all_close(vision::adjust_hue(img, std::stof(s)), tensor(f, std::string("hue.") + s), kRtol, kAtol)) << s;
}
