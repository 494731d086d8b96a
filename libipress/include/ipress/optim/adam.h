#pragma once
// Adam and AdamW with PyTorch's semantics (torch.optim.Adam / AdamW, amsgrad = false):
//   t += 1;  Adam: g += weight_decay * p  |  AdamW: p *= 1 - lr * weight_decay
//   m = beta1 m + (1 - beta1) g;  v = beta2 v + (1 - beta2) g^2
//   p -= lr / (1 - beta1^t) * m / (sqrt(v) / sqrt(1 - beta2^t) + eps)     (eps outside the sqrt)
// Parameters whose grad() is undefined are skipped and keep their own step count, as in PyTorch.
// The optimiser holds handles to the parameters (shared storage) and updates them in place.
#include <cstdint>
#include <vector>

#include "ipress/core/tensor.h"

namespace ipress::optim {

struct AdamOptions {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 0.0;
  /// false: Adam (L2 added to the gradient); true: AdamW (decoupled p *= 1 - lr * wd).
  bool decoupled_weight_decay = false;
};

/// One update on raw buffers of n floats: p (param), g (grad, read only), m, v (moments, updated);
/// step is the new 1-based step count t of this parameter.
void adam_update(float* p, const float* g, float* m, float* v, int64_t n, int64_t step,
                 const AdamOptions& options);

class Adam {
 public:
  /// Throws ipress::Error for lr < 0, eps < 0, betas outside [0, 1), weight_decay < 0, or an
  /// undefined parameter.
  Adam(std::vector<Tensor> params, const AdamOptions& options = {});
  virtual ~Adam() = default;

  /// One update of every parameter that has a gradient.
  void step();
  /// Drops every parameter's gradient.
  void zero_grad();

  double lr() const { return options_.lr; }
  void set_lr(double lr) { options_.lr = lr; }
  const AdamOptions& options() const { return options_; }

  // State, for checkpoints: moments (parameter shapes; undefined until the first step of that
  // parameter) and per-parameter step counts.
  const std::vector<Tensor>& params() const { return params_; }
  std::vector<Tensor>& exp_avg() { return exp_avg_; }
  std::vector<Tensor>& exp_avg_sq() { return exp_avg_sq_; }
  std::vector<int64_t>& steps() { return steps_; }
  const std::vector<Tensor>& exp_avg() const { return exp_avg_; }
  const std::vector<Tensor>& exp_avg_sq() const { return exp_avg_sq_; }
  const std::vector<int64_t>& steps() const { return steps_; }

 private:
  std::vector<Tensor> params_, exp_avg_, exp_avg_sq_;
  std::vector<int64_t> steps_;
  AdamOptions options_;
};

/// AdamW: Adam with decoupled weight decay and PyTorch's default weight_decay 1e-2.
struct AdamWOptions {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 1e-2;
};

class AdamW : public Adam {
 public:
  AdamW(std::vector<Tensor> params, const AdamWOptions& options = {});
};

}  // namespace ipress::optim
