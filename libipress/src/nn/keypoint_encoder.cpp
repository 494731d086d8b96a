#include "ipress/nn/keypoint_encoder.h"

#include "ipress/base/error.h"
#include "ipress/core/ops.h"

namespace ipress::nn {

ConvKeypointEncoder::ConvKeypointEncoder(const std::vector<KeypointConv>& convs, int64_t groups, int64_t keypoints,
                                         int64_t feature_dim, double temperature, Generator& gen)
    : inv_temperature_(float(1.0 / temperature)) {
  if (convs.empty() || groups < 1 || keypoints < 1 || feature_dim < 1 || !(temperature > 0))
    throw Error("ConvKeypointEncoder: needs convolutions, groups, keypoints and features >= 1 and a positive temperature");
  int64_t in = 3;
  for (size_t i = 0; i < convs.size(); ++i) {
    const KeypointConv& c = convs[i];
    const std::string n = std::to_string(i + 1);
    const Conv2dOptions options{in, c.out_channels, {c.kernel, c.kernel}, {c.stride, c.stride}, {c.kernel / 2, c.kernel / 2}};
    convs_.push_back(register_module("conv" + n, std::make_shared<Conv2d>(options, gen)));
    norms_.push_back(register_module("norm" + n, std::make_shared<GroupNorm>(groups, c.out_channels)));
    in = c.out_channels;
  }
  kp_ = register_module("keypoints", std::make_shared<Conv2d>(Conv2dOptions{in, keypoints}, gen));
  proj_ = register_module("proj", std::make_shared<Linear>(2 * keypoints, feature_dim, gen));
}

Tensor ConvKeypointEncoder::forward(const Tensor& x) {
  Tensor h = x;
  for (size_t i = 0; i < convs_.size(); ++i) h = relu(norms_[i]->forward(convs_[i]->forward(h)));
  Tensor logits = kp_->forward(h);
  if (inv_temperature_ != 1.f) logits = logits * inv_temperature_;
  return proj_->forward(flatten(spatial_softmax(logits), 1));
}

}  // namespace ipress::nn
