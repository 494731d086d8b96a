#pragma once
// Normalisation layers with PyTorch's names and defaults (weight 1, bias 0).
//   BatchNorm2d: x (N,C,H,W). Buffers running_mean (C) = 0, running_var (C) = 1 and
//     num_batches_tracked () = 0 (float32 here; int64 in PyTorch, converted on load). Training:
//     batch statistics, running stats updated with momentum (UNBIASED variance) and
//     num_batches_tracked += 1; eval: running statistics. track_running_stats = false: batch
//     statistics in both modes and no buffers.
//   GroupNorm: x (N,C,*), C divisible by num_groups; weight/bias (C).
//   LayerNorm: normalises the trailing dims equal to normalized_shape; weight/bias of that shape.
// Wrong input shapes throw ipress::Error naming the layer and the shapes.
#include <vector>

#include "ipress/nn/module.h"

namespace ipress::nn {

struct BatchNorm2dOptions {
  int64_t num_features = 0;
  float eps = 1e-5f;
  float momentum = 0.1f;
  bool affine = true;
  bool track_running_stats = true;
};

class BatchNorm2d : public UnaryModule {
 public:
  using Options = BatchNorm2dOptions;
  explicit BatchNorm2d(const Options& options);
  explicit BatchNorm2d(int64_t num_features) : BatchNorm2d(Options{num_features}) {}
  std::string type_name() const override { return "BatchNorm2d"; }
  Tensor forward(const Tensor& x) override;
  const Options& options() const { return options_; }
  Tensor weight, bias, running_mean, running_var, num_batches_tracked;

 private:
  Options options_;
};

struct GroupNormOptions {
  int64_t num_groups = 0;
  int64_t num_channels = 0;
  float eps = 1e-5f;
  bool affine = true;
};

class GroupNorm : public UnaryModule {
 public:
  using Options = GroupNormOptions;
  explicit GroupNorm(const Options& options);
  GroupNorm(int64_t num_groups, int64_t num_channels) : GroupNorm(Options{num_groups, num_channels}) {}
  std::string type_name() const override { return "GroupNorm"; }
  Tensor forward(const Tensor& x) override;
  const Options& options() const { return options_; }
  Tensor weight, bias;

 private:
  Options options_;
};

struct LayerNormOptions {
  std::vector<int64_t> normalized_shape;
  float eps = 1e-5f;
  bool elementwise_affine = true;
};

class LayerNorm : public UnaryModule {
 public:
  using Options = LayerNormOptions;
  explicit LayerNorm(const Options& options);
  explicit LayerNorm(int64_t dim) : LayerNorm(Options{{dim}}) {}
  std::string type_name() const override { return "LayerNorm"; }
  Tensor forward(const Tensor& x) override;
  const Options& options() const { return options_; }
  Tensor weight, bias;

 private:
  Options options_;
};

}  // namespace ipress::nn
