// Losses (mean reduction). Targets are constants; gradients flow to predictions/logits only.
#include <algorithm>
#include <cmath>
#include <memory>

#include "ipress/core/ops.h"
#include "ipress/kernels/softmax.h"
#include "ops_util.h"

namespace ipress {

using detail::check_input;

Tensor mse_loss(const Tensor& pred, const Tensor& target) {
  check_input("mse_loss", pred, "prediction");
  check_input("mse_loss", target, "target");
  if (pred.shape() != target.shape()) {
    throw Error("mse_loss: prediction " + pred.shape().str() + " and target " +
                target.shape().str() + " differ in shape");
  }
  const int64_t n = pred.numel();
  const float* pp = pred.data();
  const float* pt = target.data();
  double acc = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double d = double(pp[i]) - pt[i];
    acc += d * d;
  }
  Tensor out = scalar_tensor(static_cast<float>(acc / n));
  if (needs_grad({&pred})) {
    Tensor ps = pred.detach(), ts = target.detach();
    record_op("mse_loss", out, {pred}, [ps, ts, n](const Tensor& g) {
      const float scale = 2.f * g.item() / static_cast<float>(n);
      Tensor dx = empty(ps.shape());
      const float* pp = ps.data();
      const float* pt = ts.data();
      float* pd = dx.data();
      for (int64_t i = 0; i < n; ++i) pd[i] = scale * (pp[i] - pt[i]);
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

Tensor cross_entropy(const Tensor& logits, const std::vector<int64_t>& targets,
                     const Tensor& class_weights) {
  check_input("cross_entropy", logits, "logits");
  if (logits.ndim() != 2) {
    throw Error("cross_entropy: logits " + logits.shape().str() + " are not (N,C)");
  }
  const int64_t N = logits.dim(0), C = logits.dim(1);
  if (static_cast<int64_t>(targets.size()) != N) {
    throw Error("cross_entropy: " + std::to_string(targets.size()) + " targets for logits " +
                logits.shape().str());
  }
  if (class_weights.defined() && class_weights.shape() != Shape{C}) {
    throw Error("cross_entropy: class weights " + class_weights.shape().str() + " for logits " +
                logits.shape().str() + " (need (" + std::to_string(C) + "))");
  }
  for (int64_t i = 0; i < N; ++i) {
    if (targets[i] < 0 || targets[i] >= C) {
      throw Error("cross_entropy: target " + std::to_string(targets[i]) + " at row " +
                  std::to_string(i) + " outside [0, " + std::to_string(C) + ")");
    }
  }
  Tensor logp = empty(logits.shape());
  kernels::log_softmax_forward(N, C, logits.data(), logp.data());
  const float* lp = logp.data();
  const float* w = class_weights.defined() ? class_weights.data() : nullptr;
  double acc = 0, wsum = 0;
  for (int64_t i = 0; i < N; ++i) {
    const double wi = w ? w[targets[i]] : 1.0;
    acc -= wi * lp[i * C + targets[i]];
    wsum += wi;
  }
  if (wsum == 0) throw Error("cross_entropy: the target classes have total weight 0");
  Tensor out = scalar_tensor(static_cast<float>(acc / wsum));
  if (needs_grad({&logits})) {
    auto t = std::make_shared<std::vector<int64_t>>(targets);
    Tensor ws = class_weights.defined() ? class_weights.detach() : Tensor();
    record_op("cross_entropy", out, {logits}, [logp, t, ws, N, C, wsum](const Tensor& g) {
      // d/dlogit_ij = w_i (softmax_ij - [j == t_i]) / sum w
      const float scale = g.item() / static_cast<float>(wsum);
      Tensor dx = empty(logp.shape());
      const float* lp = logp.data();
      float* pd = dx.data();
      for (int64_t i = 0; i < N; ++i) {
        const int64_t ti = (*t)[i];
        const float wi = (ws.defined() ? ws.data()[ti] : 1.f) * scale;
        for (int64_t j = 0; j < C; ++j) {
          pd[i * C + j] = wi * (std::exp(lp[i * C + j]) - (j == ti ? 1.f : 0.f));
        }
      }
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

Tensor bce_with_logits(const Tensor& logits, const Tensor& targets, const Tensor& pos_weight) {
  check_input("bce_with_logits", logits, "logits");
  check_input("bce_with_logits", targets, "targets");
  if (logits.shape() != targets.shape()) {
    throw Error("bce_with_logits: logits " + logits.shape().str() + " and targets " +
                targets.shape().str() + " differ in shape");
  }
  const int64_t n = logits.numel();
  const int64_t C = logits.ndim() ? logits.dim(-1) : 1;
  if (pos_weight.defined() && pos_weight.numel() != C && pos_weight.numel() != 1) {
    throw Error("bce_with_logits: pos_weight " + pos_weight.shape().str() +
                " does not broadcast over the last dim of logits " + logits.shape().str());
  }
  const float* px = logits.data();
  const float* pt = targets.data();
  const float* pw = pos_weight.defined() ? pos_weight.data() : nullptr;
  const int64_t pw_n = pos_weight.defined() ? pos_weight.numel() : 1;
  double acc = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double x = px[i], t = pt[i];
    const double lw = pw ? 1.0 + (pw[i % pw_n] - 1.0) * t : 1.0;
    // (1 - t) x + lw * log(1 + exp(-x)), with log(1 + exp(-x)) computed stably
    const double sp = std::log1p(std::exp(-std::fabs(x))) + std::max(-x, 0.0);
    acc += (1.0 - t) * x + lw * sp;
  }
  Tensor out = scalar_tensor(static_cast<float>(acc / n));
  if (needs_grad({&logits})) {
    Tensor xs = logits.detach(), ts = targets.detach();
    Tensor ws = pos_weight.defined() ? pos_weight.detach() : Tensor();
    record_op("bce_with_logits", out, {logits}, [xs, ts, ws, n, pw_n](const Tensor& g) {
      // d/dx = (1 - t) - lw * sigmoid(-x)
      const float scale = g.item() / static_cast<float>(n);
      Tensor dx = empty(xs.shape());
      const float* px = xs.data();
      const float* pt = ts.data();
      const float* pw = ws.defined() ? ws.data() : nullptr;
      float* pd = dx.data();
      for (int64_t i = 0; i < n; ++i) {
        const float x = px[i], t = pt[i];
        const float lw = pw ? 1.f + (pw[i % pw_n] - 1.f) * t : 1.f;
        const float sig_neg = x >= 0 ? std::exp(-x) / (1.f + std::exp(-x)) : 1.f / (1.f + std::exp(x));
        pd[i] = scale * ((1.f - t) - lw * sig_neg);
      }
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

}  // namespace ipress
