#pragma once
// Colour adjustments with torchvision.transforms.functional's semantics (v0.14) on float images
// (...,3,H,W) with values in [0,1]; each returns a new tensor clamped to [0,1]:
//   blend(a, b, f) = clamp(f a + (1 - f) b, 0, 1)
//   grayscale      = 0.2989 R + 0.587 G + 0.114 B
//   brightness f: blend(img, 0, f); contrast f: blend(img, mean(grayscale over the image), f);
//   saturation f: blend(img, grayscale, f); hue h in [-0.5, 0.5]: HSV (torchvision's _rgb2hsv),
//   H = (H + h) mod 1, back to RGB; sharpness f: blend(img, blurred, f) where blurred is the
//   [[1,1,1],[1,5,1],[1,1,1]]/13 depthwise filter on the interior and the image on the border
//   (images with H or W <= 2 are returned unchanged).
// ColorJitter draws per image: the four factors uniform in [max(0, 1 - b), 1 + b] (hue in [-h, h]),
// applied in a random order (as torchvision's ColorJitter), then sharpness with a factor uniform in
// [max(0, 1 - s), 1 + s] (as a RandomAdjustSharpness after the jitter); a zero strength disables
// that op. All randomness from the given Generator, drawn image by image before the images are
// processed in parallel (same result for any thread count). Wrong shapes (channel dim != 3) throw ipress::Error.
#include "ipress/base/rng.h"
#include "ipress/core/tensor.h"

namespace ipress::vision {

Tensor rgb_to_grayscale(const Tensor& img);  // (...,3,H,W) -> (...,1,H,W)
Tensor adjust_brightness(const Tensor& img, float factor);
Tensor adjust_contrast(const Tensor& img, float factor);
Tensor adjust_saturation(const Tensor& img, float factor);
Tensor adjust_hue(const Tensor& img, float hue_factor);
Tensor adjust_sharpness(const Tensor& img, float factor);

struct ColorJitterOptions {
  float brightness = 0.f, contrast = 0.f, saturation = 0.f, hue = 0.f;  // hue <= 0.5
  float sharpness = 0.f;
};

/// The policy's training augmentation (issue #6): the ColorJitter magnitudes of Diffusion Policy's
/// real-robot successors (UMI's DP workspace, GR00T's video transforms) brightness 0.3, contrast
/// 0.4, saturation 0.5, hue 0.08, plus sharpness 0.5 (factor in [0.5, 1.5]; the paper names the op,
/// not its strength). DP's own hybrid workspace only crops.
inline ColorJitterOptions policy_color_jitter() { return {0.3f, 0.4f, 0.5f, 0.08f, 0.5f}; }

/// Independent jitter for each image of (N,3,H,W) (or one image (3,H,W)).
/// slice: the images are rows of a larger batch whose draws this call makes (base/rng.h RowSlice).
Tensor color_jitter(const Tensor& images, const ColorJitterOptions& options, Generator& gen, const RowSlice& slice = {});

}  // namespace ipress::vision
