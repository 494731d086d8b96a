#pragma once
// Pooling modules over x (N,C,H,W), parameter-free wrappers of core/ops.h:
//   MaxPool2d (padding is -inf), AvgPool2d (count_include_pad = true), and
//   AdaptiveAvgPool2d(1) as GlobalAvgPool2d -> (N,C,1,1). stride 0 means stride = kernel.
#include "ipress/nn/module.h"

namespace ipress::nn {

class MaxPool2d : public UnaryModule {
 public:
  explicit MaxPool2d(int64_t kernel, int64_t stride = 0, int64_t padding = 0)
      : kernel_(kernel), stride_(stride), padding_(padding) {}
  std::string type_name() const override { return "MaxPool2d"; }
  Tensor forward(const Tensor& x) override;

 private:
  int64_t kernel_, stride_, padding_;
};

class AvgPool2d : public UnaryModule {
 public:
  explicit AvgPool2d(int64_t kernel, int64_t stride = 0, int64_t padding = 0)
      : kernel_(kernel), stride_(stride), padding_(padding) {}
  std::string type_name() const override { return "AvgPool2d"; }
  Tensor forward(const Tensor& x) override;

 private:
  int64_t kernel_, stride_, padding_;
};

class GlobalAvgPool2d : public UnaryModule {
 public:
  std::string type_name() const override { return "AdaptiveAvgPool2d"; }
  Tensor forward(const Tensor& x) override;
};

}  // namespace ipress::nn
