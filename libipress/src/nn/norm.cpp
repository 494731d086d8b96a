#include "ipress/nn/norm.h"

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"

namespace ipress::nn {

BatchNorm2d::BatchNorm2d(const Options& o) : options_(o) {
  if (o.num_features <= 0) throw Error("BatchNorm2d: num_features must be positive");
  if (o.momentum < 0.f || o.momentum > 1.f) throw Error("BatchNorm2d: momentum must be in [0, 1]");
  if (o.affine) {
    weight = register_parameter("weight", ones({o.num_features}));
    bias = register_parameter("bias", zeros({o.num_features}));
  }
  if (o.track_running_stats) {
    running_mean = register_buffer("running_mean", zeros({o.num_features}));
    running_var = register_buffer("running_var", ones({o.num_features}));
    num_batches_tracked = register_buffer("num_batches_tracked", zeros(Shape{}));
  }
}

Tensor BatchNorm2d::forward(const Tensor& x) {
  if (x.ndim() != 4 || x.dim(1) != options_.num_features)
    throw Error("BatchNorm2d(" + std::to_string(options_.num_features) + "): expected input (N," +
                std::to_string(options_.num_features) + ",H,W), got " + shape_str(x));
  const bool use_batch_stats = is_training() || !options_.track_running_stats;
  if (is_training() && options_.track_running_stats) {
    num_batches_tracked.data()[0] += 1.f;
    return batch_norm(x, weight, bias, running_mean, running_var, true, options_.momentum, options_.eps);
  }
  return batch_norm(x, weight, bias, use_batch_stats ? Tensor() : running_mean,
                    use_batch_stats ? Tensor() : running_var, use_batch_stats, options_.momentum,
                    options_.eps);
}

GroupNorm::GroupNorm(const Options& o) : options_(o) {
  if (o.num_groups <= 0 || o.num_channels <= 0 || o.num_channels % o.num_groups != 0)
    throw Error("GroupNorm: num_channels " + std::to_string(o.num_channels) +
                " must be a positive multiple of num_groups " + std::to_string(o.num_groups));
  if (o.affine) {
    weight = register_parameter("weight", ones({o.num_channels}));
    bias = register_parameter("bias", zeros({o.num_channels}));
  }
}

Tensor GroupNorm::forward(const Tensor& x) {
  if (x.ndim() < 2 || x.dim(1) != options_.num_channels)
    throw Error("GroupNorm(" + std::to_string(options_.num_groups) + "," +
                std::to_string(options_.num_channels) + "): expected input (N," +
                std::to_string(options_.num_channels) + ",*), got " + shape_str(x));
  return group_norm(x, options_.num_groups, weight, bias, options_.eps);
}

LayerNorm::LayerNorm(const Options& o) : options_(o) {
  if (o.normalized_shape.empty()) throw Error("LayerNorm: normalized_shape is empty");
  for (int64_t d : o.normalized_shape)
    if (d <= 0) throw Error("LayerNorm: normalized_shape " + Shape(o.normalized_shape).str() + " must be positive");
  if (o.elementwise_affine) {
    weight = register_parameter("weight", ones(Shape(o.normalized_shape)));
    bias = register_parameter("bias", zeros(Shape(o.normalized_shape)));
  }
}

Tensor LayerNorm::forward(const Tensor& x) {
  const auto& ns = options_.normalized_shape;
  bool ok = x.ndim() >= int64_t(ns.size());
  for (size_t i = 0; ok && i < ns.size(); ++i) ok = x.dim(x.ndim() - int64_t(ns.size()) + int64_t(i)) == ns[i];
  if (!ok)
    throw Error("LayerNorm" + Shape(ns).str() + ": input " + shape_str(x) + " does not end in " + Shape(ns).str());
  return layer_norm(x, Shape(ns), weight, bias, options_.eps);
}

}  // namespace ipress::nn
