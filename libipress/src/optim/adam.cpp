#include "ipress/optim/adam.h"

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/base/threads.h"

namespace ipress::optim {

void adam_update(float* p, const float* g, float* m, float* v, int64_t n, int64_t step,
                 const AdamOptions& o) {
  const double bias_correction1 = 1.0 - std::pow(o.beta1, double(step));
  const double bias_correction2_sqrt = std::sqrt(1.0 - std::pow(o.beta2, double(step)));
  const float step_size = float(o.lr / bias_correction1);
  const float b1 = float(o.beta1), b2 = float(o.beta2);
  const float one_minus_b1 = float(1.0 - o.beta1), one_minus_b2 = float(1.0 - o.beta2);
  const float wd = float(o.weight_decay), eps = float(o.eps), bc2 = float(bias_correction2_sqrt);
  const float decay = float(1.0 - o.lr * o.weight_decay);
  // Element-wise, so the result does not depend on the thread count.
#pragma omp parallel for schedule(static) num_threads(num_threads()) if (n >= (int64_t(1) << 16))
  for (int64_t i = 0; i < n; ++i) {
    float grad = g[i];
    if (o.weight_decay != 0.0) {
      if (o.decoupled_weight_decay)
        p[i] *= decay;
      else
        grad += wd * p[i];
    }
    m[i] = m[i] * b1 + one_minus_b1 * grad;
    v[i] = v[i] * b2 + one_minus_b2 * grad * grad;
    const float denom = std::sqrt(v[i]) / bc2 + eps;
    p[i] -= step_size * (m[i] / denom);
  }
}

Adam::Adam(std::vector<Tensor> params, const AdamOptions& options)
    : params_(std::move(params)), options_(options) {
  const auto& o = options_;
  if (!(o.lr >= 0.0)) throw Error("Adam: invalid learning rate " + std::to_string(o.lr));
  if (!(o.eps >= 0.0)) throw Error("Adam: invalid eps " + std::to_string(o.eps));
  if (!(o.beta1 >= 0.0 && o.beta1 < 1.0) || !(o.beta2 >= 0.0 && o.beta2 < 1.0))
    throw Error("Adam: betas must be in [0, 1), got (" + std::to_string(o.beta1) + ", " +
                std::to_string(o.beta2) + ")");
  if (!(o.weight_decay >= 0.0)) throw Error("Adam: invalid weight_decay " + std::to_string(o.weight_decay));
  for (size_t i = 0; i < params_.size(); ++i)
    if (!params_[i].defined()) throw Error("Adam: parameter " + std::to_string(i) + " is undefined");
  exp_avg_.resize(params_.size());
  exp_avg_sq_.resize(params_.size());
  steps_.assign(params_.size(), 0);
}

void Adam::step() {
  for (size_t i = 0; i < params_.size(); ++i) {
    Tensor& p = params_[i];
    const Tensor g = p.grad();
    if (!g.defined()) continue;
    if (!exp_avg_[i].defined()) {
      exp_avg_[i] = zeros(p.shape());
      exp_avg_sq_[i] = zeros(p.shape());
    }
    if (exp_avg_[i].shape() != p.shape() || exp_avg_sq_[i].shape() != p.shape())
      throw Error("Adam: state of parameter " + std::to_string(i) + " has shape " +
                  shape_str(exp_avg_[i]) + ", parameter has " + p.shape().str());
    steps_[i] += 1;
    adam_update(p.data(), g.data(), exp_avg_[i].data(), exp_avg_sq_[i].data(), p.numel(), steps_[i],
                options_);
  }
}

void Adam::zero_grad() {
  for (Tensor& p : params_) p.zero_grad();
}

AdamW::AdamW(std::vector<Tensor> params, const AdamWOptions& o)
    : Adam(std::move(params), AdamOptions{o.lr, o.beta1, o.beta2, o.eps, o.weight_decay, true}) {}

}  // namespace ipress::optim
