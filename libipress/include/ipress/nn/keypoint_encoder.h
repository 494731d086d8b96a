#pragma once
// The small image encoders of the Diffusion Policy (below ResNet-18; diffusion/policy.h "tiny" and
// "small"): convolutions, each followed by GroupNorm and ReLU, then a 1x1 conv to K keypoint maps,
// SpatialSoftmax (K x (x, y)) of the maps divided by the temperature, and Linear(2K, F) (no final
// ReLU: it starts features dead). Children "conv<i>", "norm<i>" (i from 1), "keypoints", "proj".
// Input (N, 3, H, W) in [-1, 1]; output (N, F).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ipress/base/rng.h"
#include "ipress/nn/conv.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/module.h"
#include "ipress/nn/norm.h"

namespace ipress::nn {

/// One convolution of the stack: output channels, square kernel (padding kernel / 2), stride.
struct KeypointConv {
  int64_t out_channels, kernel, stride;
};

class ConvKeypointEncoder : public UnaryModule {
 public:
  /// temperature > 0 divides the keypoint logits before the spatial softmax (1: none).
  ConvKeypointEncoder(const std::vector<KeypointConv>& convs, int64_t groups, int64_t keypoints, int64_t feature_dim,
                      double temperature, Generator& gen);
  std::string type_name() const override { return "ConvKeypointEncoder"; }
  Tensor forward(const Tensor& x) override;

 private:
  std::vector<std::shared_ptr<Conv2d>> convs_;
  std::vector<std::shared_ptr<GroupNorm>> norms_;
  std::shared_ptr<Conv2d> kp_;
  std::shared_ptr<Linear> proj_;
  float inv_temperature_;
};

}  // namespace ipress::nn
