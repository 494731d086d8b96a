#pragma once
// Image crops of Diffusion Policy's crop randomiser (diffusion_policy/model/vision/crop_randomizer.py)
// and the [0,1] -> [-1,1] image range of its normaliser. Images are float tensors (N,C,H,W).
//   random_crop: an independent offset per image (per sample and per obs frame, flattened into N):
//     h0 = floor(U * (H - ch)), w0 = floor(U * (W - cw)), U ~ [0,1) from gen (h then w, image by
//     image), so h0 in [0, H - ch - 1] when H > ch, 0 when H == ch.
//   center_crop (eval): torchvision's offset round((H - ch) / 2) with Python's round-half-even.
// Crop sizes must be positive and no larger than the image (ipress::Error otherwise).
#include <cstdint>
#include <vector>

#include "ipress/base/rng.h"
#include "ipress/core/tensor.h"

namespace ipress::vision {

/// uint8 frames (N,H,W,3) row-major (obs/wrist_rgb) -> float (N,3,H,W) in [0,1] (x / 255).
Tensor frames_to_tensor(const uint8_t* frames, int64_t n, int64_t height, int64_t width);
/// x -> 2x - 1 (element-wise; DP's image range normaliser).
Tensor to_signed_unit(const Tensor& images);

/// Crop (N,C,H,W) at per-image offsets (top[i], left[i]) to (N,C,ch,cw).
Tensor crop_at(const Tensor& images, const std::vector<int64_t>& top, const std::vector<int64_t>& left, int64_t ch,
               int64_t cw);
/// slice: the images are rows of a larger batch whose offsets this call draws (base/rng.h RowSlice).
Tensor random_crop(const Tensor& images, int64_t ch, int64_t cw, Generator& gen, const RowSlice& slice = {});
Tensor center_crop(const Tensor& images, int64_t ch, int64_t cw);

}  // namespace ipress::vision
