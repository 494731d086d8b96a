#include "ipress/optim/clip.h"

#include <cmath>

#include "ipress/base/error.h"

namespace ipress::optim {

double clip_grad_norm_(const std::vector<Tensor>& params, double max_norm) {
  if (!(max_norm > 0.0)) throw Error("clip_grad_norm_: max_norm must be positive, got " + std::to_string(max_norm));
  double sum_sq = 0.0;
  for (const Tensor& p : params) {
    const Tensor g = p.grad();
    if (!g.defined()) continue;
    const float* d = g.data();
    for (int64_t i = 0; i < g.numel(); ++i) sum_sq += double(d[i]) * double(d[i]);
  }
  const double total = std::sqrt(sum_sq);
  const double coef = max_norm / (total + 1e-6);
  if (coef < 1.0) {
    for (const Tensor& p : params) {
      const Tensor g = p.grad();
      if (!g.defined()) continue;
      // A fresh tensor: the stored gradient may share storage with a tensor the caller holds.
      Tensor scaled = g.clone();
      float* d = scaled.data();
      for (int64_t i = 0; i < scaled.numel(); ++i) d[i] = float(d[i] * coef);
      Tensor target = p;
      target.set_grad(scaled);
    }
  }
  return total;
}

}  // namespace ipress::optim
