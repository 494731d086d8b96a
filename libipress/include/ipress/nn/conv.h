#pragma once
// Convolution layers with PyTorch's parameter names, layouts and default initialisation
// (weight kaiming_uniform(a=sqrt(5)), bias U(-1/sqrt(fan_in), 1/sqrt(fan_in)); groups = 1).
//   Conv1d:          x (N,Cin,L)   -> (N,Cout,OL),    weight (Cout,Cin,K)
//   Conv2d:          x (N,Cin,H,W) -> (N,Cout,OH,OW), weight (Cout,Cin,KH,KW)
//   ConvTranspose1d: x (N,Cin,L)   -> (N,Cout,(L-1)*stride - 2*padding + dilation*(K-1) + output_padding + 1),
//                    weight (Cin,Cout,K); PyTorch's fan_in for it is Cout*K.
// Bad options (non-positive sizes/strides, negative padding) throw ipress::Error.
#include <array>
#include <memory>

#include "ipress/base/rng.h"
#include "ipress/nn/module.h"

namespace ipress::kernels {
struct Bf16ConvWeights;
}

namespace ipress::nn {

struct Conv1dOptions {
  int64_t in_channels = 0;
  int64_t out_channels = 0;
  int64_t kernel_size = 1;
  int64_t stride = 1;
  int64_t padding = 0;
  int64_t dilation = 1;
  bool bias = true;
};

class Conv1d : public UnaryModule {
 public:
  using Options = Conv1dOptions;
  Conv1d(const Options& options, Generator& gen);
  std::string type_name() const override { return "Conv1d"; }
  Tensor forward(const Tensor& x) override;
  const Options& options() const { return options_; }
  Tensor weight, bias;

  /// Inference with bfloat16 weights: keeps a copy of weight rounded to bfloat16
  /// (kernels::Bf16ConvWeights), which forward() then reads instead of weight when autograd is
  /// off, the matmul precision is kMedium and the output has at most 16 positions (a batch-1
  /// 1-D U-Net). The copy does not follow later changes of weight: prepare again or drop it.
  void prepare_bf16_inference();
  void drop_bf16_inference() { bf16_.reset(); }
  bool bf16_inference_prepared() const { return bf16_ != nullptr; }

 private:
  Options options_;
  std::shared_ptr<const kernels::Bf16ConvWeights> bf16_;
};

/// Conv1d::prepare_bf16_inference on every Conv1d in m's tree (e.g. a loaded policy whose weights
/// no longer change); returns how many.
int prepare_bf16_inference(Module& m);

struct Conv2dOptions {
  int64_t in_channels = 0;
  int64_t out_channels = 0;
  std::array<int64_t, 2> kernel_size = {1, 1};  // (h, w)
  std::array<int64_t, 2> stride = {1, 1};
  std::array<int64_t, 2> padding = {0, 0};
  std::array<int64_t, 2> dilation = {1, 1};
  bool bias = true;
};

class Conv2d : public UnaryModule {
 public:
  using Options = Conv2dOptions;
  Conv2d(const Options& options, Generator& gen);
  std::string type_name() const override { return "Conv2d"; }
  Tensor forward(const Tensor& x) override;
  const Options& options() const { return options_; }
  Tensor weight, bias;

 private:
  Options options_;
};

struct ConvTranspose1dOptions {
  int64_t in_channels = 0;
  int64_t out_channels = 0;
  int64_t kernel_size = 1;
  int64_t stride = 1;
  int64_t padding = 0;
  int64_t output_padding = 0;
  int64_t dilation = 1;
  bool bias = true;
};

class ConvTranspose1d : public UnaryModule {
 public:
  using Options = ConvTranspose1dOptions;
  ConvTranspose1d(const Options& options, Generator& gen);
  std::string type_name() const override { return "ConvTranspose1d"; }
  Tensor forward(const Tensor& x) override;
  const Options& options() const { return options_; }
  Tensor weight, bias;

 private:
  Options options_;
};

}  // namespace ipress::nn
