#pragma once
// Finite-difference gradient check for ipress ops (tests only).
//
// gradcheck(f, inputs, opts): marks every input requires_grad, evaluates out = f(inputs), and
// backpropagates loss = sum(out * w) with fixed random weights w. For each input it then picks
// opts.samples random elements (all of them if fewer) and compares the analytic gradient with
// a double-precision central difference of the same loss (f evaluated in float, the weighted
// sum accumulated in double), step h = opts.step * max(1, |x_i|). Passes when
// |analytic - numeric| <= atol + rtol * |numeric| at every sampled element.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <sstream>
#include <vector>

#include "ipress/base/rng.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/core/tensor.h"

namespace ipress::testing {

struct GradcheckOptions {
  int samples = 20;          // random elements checked per input
  double step = 1e-3;        // relative finite-difference step
  double atol = 1e-3;
  double rtol = 1e-2;
  uint64_t seed = 1234;
  std::vector<bool> check;   // per input: check its gradient (default: all)
};

using OpFn = std::function<Tensor(const std::vector<Tensor>&)>;

inline double weighted_sum(const Tensor& out, const Tensor& w) {
  const float* po = out.data();
  const float* pw = w.data();
  double s = 0;
  for (int64_t i = 0; i < out.numel(); ++i) s += double(po[i]) * pw[i];
  return s;
}

inline ::testing::AssertionResult gradcheck(const OpFn& f, std::vector<Tensor> inputs,
                                            const GradcheckOptions& opts = {}) {
  for (Tensor& t : inputs) {
    t.zero_grad();
    t.set_requires_grad(true);
  }
  Tensor out = f(inputs);
  Generator gen(opts.seed);
  Tensor w = randn(out.shape(), gen);
  sum(mul(out, w)).backward();

  std::ostringstream failures;
  int n_fail = 0;
  for (size_t k = 0; k < inputs.size(); ++k) {
    if (!opts.check.empty() && !opts.check[k]) continue;
    Tensor& x = inputs[k];
    const Tensor g = x.grad();
    if (!g.defined()) {
      return ::testing::AssertionFailure() << "input " << k << " got no gradient";
    }
    std::vector<int64_t> idx;
    if (x.numel() <= opts.samples) {
      for (int64_t i = 0; i < x.numel(); ++i) idx.push_back(i);
    } else {
      for (int s = 0; s < opts.samples; ++s) idx.push_back(int64_t(gen.uniform_int(x.numel())));
    }
    for (int64_t i : idx) {
      float* p = x.data() + i;
      const float orig = *p;
      const double h = opts.step * std::max(1.0, std::fabs(double(orig)));
      double lp, lm;
      {
        NoGradGuard no_grad;
        *p = static_cast<float>(orig + h);
        const double hp = double(*p) - orig;  // the step actually taken in float
        lp = weighted_sum(f(inputs), w);
        *p = static_cast<float>(orig - h);
        const double hm = orig - double(*p);
        lm = weighted_sum(f(inputs), w);
        *p = orig;
        const double numeric = (lp - lm) / (hp + hm);
        const double analytic = g.data()[i];
        const double err = std::fabs(analytic - numeric);
        if (!(err <= opts.atol + opts.rtol * std::fabs(numeric))) {
          if (++n_fail <= 5) {
            failures << "\n  input " << k << " " << x.shape().str() << " element " << i
                     << ": analytic " << analytic << " numeric " << numeric;
          }
        }
      }
    }
  }
  if (n_fail) {
    return ::testing::AssertionFailure()
           << n_fail << " gradient mismatches (atol " << opts.atol << ", rtol " << opts.rtol
           << ")" << failures.str();
  }
  return ::testing::AssertionSuccess();
}

}  // namespace ipress::testing
