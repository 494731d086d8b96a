#pragma once
// nn::Linear: y = x W^T + b, x (..., in_features) -> (..., out_features). Parameters "weight"
// (out, in) and "bias" (out) as PyTorch, initialised as PyTorch does: weight
// kaiming_uniform(a=sqrt(5)) = U(-1/sqrt(in), 1/sqrt(in)), bias U(-1/sqrt(in), 1/sqrt(in)).
#include "ipress/base/rng.h"
#include "ipress/nn/module.h"

namespace ipress::nn {

struct LinearOptions {
  int64_t in_features = 0;
  int64_t out_features = 0;
  bool bias = true;
  /// Compute in float32 even under --matmul-precision medium (forward and backward).
  bool float32 = false;
};

class Linear : public UnaryModule {
 public:
  using Options = LinearOptions;
  Linear(const Options& options, Generator& gen);
  Linear(int64_t in_features, int64_t out_features, Generator& gen)
      : Linear(Options{in_features, out_features, true, false}, gen) {}

  std::string type_name() const override { return "Linear"; }
  Tensor forward(const Tensor& x) override;
  /// ipress::linear_leading_rows with this layer's parameters: x (B, r, in) the first r of each
  /// item's full_rows rows.
  Tensor forward_leading_rows(const Tensor& x, int64_t full_rows);

  const Options& options() const { return options_; }
  Tensor weight;  // (out, in)
  Tensor bias;    // (out) or undefined

 private:
  Options options_;
};

}  // namespace ipress::nn
