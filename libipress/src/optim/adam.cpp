#include "ipress/optim/adam.h"

#include <algorithm>
#include <cmath>

#if defined(__AVX512F__)
#include <immintrin.h>
// GCC 12's _mm512_sqrt_ps starts from _mm512_undefined_ps(), which -Wmaybe-uninitialized reports
// once inlined (a known false positive of the headers).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#endif

#include "ipress/base/error.h"
#include "ipress/base/threads.h"

namespace ipress::optim {

namespace {

// The update's constants for one step.
struct AdamStep {
  float step_size, b1, b2, one_minus_b1, one_minus_b2, wd, eps, bc2, decay;
  bool decoupled, decay_weights;
};

// Elements [i0, i1) one at a time. The operations are pinned (explicit fma, nothing left to the
// compiler's contraction) so that this tail and the vector loop below give the same bits as the
// loop GCC compiled for the earlier scalar code:
//   decoupled: p = p * decay                       coupled: g = fma(wd, p, g)
//   m = fma(m, b1, (1 - b1) g);  v = fma(v, b2, ((1 - b2) g) g)
//   p = fma(-(m / (sqrt(v) / bc2 + eps)), step_size, p)
void update_scalar(float* p, const float* g, float* m, float* v, int64_t i0, int64_t i1,
                   const AdamStep& s) {
  for (int64_t i = i0; i < i1; ++i) {
    float grad = g[i];
    if (s.decay_weights) {
      if (s.decoupled) p[i] *= s.decay;
      else grad = std::fma(s.wd, p[i], grad);
    }
    m[i] = std::fma(m[i], s.b1, s.one_minus_b1 * grad);
    v[i] = std::fma(v[i], s.b2, (s.one_minus_b2 * grad) * grad);
    const float denom = std::sqrt(v[i]) / s.bc2 + s.eps;
    p[i] = std::fma(-(m[i] / denom), s.step_size, p[i]);
  }
}

// Elements [i0, i1): 16 at a time with AVX-512 (the same operations, each correctly rounded as
// the scalar ones), the rest through update_scalar.
void update_range(float* p, const float* g, float* m, float* v, int64_t i0, int64_t i1,
                  const AdamStep& s) {
  int64_t i = i0;
#if defined(__AVX512F__)
  const __m512 step = _mm512_set1_ps(s.step_size), b1 = _mm512_set1_ps(s.b1),
               b2 = _mm512_set1_ps(s.b2), c1 = _mm512_set1_ps(s.one_minus_b1),
               c2 = _mm512_set1_ps(s.one_minus_b2), wd = _mm512_set1_ps(s.wd),
               eps = _mm512_set1_ps(s.eps), bc2 = _mm512_set1_ps(s.bc2),
               decay = _mm512_set1_ps(s.decay);
  for (; i + 16 <= i1; i += 16) {
    __m512 pv = _mm512_loadu_ps(p + i), gv = _mm512_loadu_ps(g + i);
    if (s.decay_weights) {
      if (s.decoupled) pv = _mm512_mul_ps(pv, decay);
      else gv = _mm512_fmadd_ps(wd, pv, gv);
    }
    const __m512 mv = _mm512_fmadd_ps(_mm512_loadu_ps(m + i), b1, _mm512_mul_ps(c1, gv));
    const __m512 vv =
        _mm512_fmadd_ps(_mm512_loadu_ps(v + i), b2, _mm512_mul_ps(_mm512_mul_ps(c2, gv), gv));
    _mm512_storeu_ps(m + i, mv);
    _mm512_storeu_ps(v + i, vv);
    const __m512 denom = _mm512_add_ps(_mm512_div_ps(_mm512_sqrt_ps(vv), bc2), eps);
    _mm512_storeu_ps(p + i, _mm512_fnmadd_ps(_mm512_div_ps(mv, denom), step, pv));
  }
#endif
  update_scalar(p, g, m, v, i, i1, s);
}

}  // namespace

void adam_update(float* p, const float* g, float* m, float* v, int64_t n, int64_t step,
                 const AdamOptions& o) {
  const double bias_correction1 = 1.0 - std::pow(o.beta1, double(step));
  const double bias_correction2_sqrt = std::sqrt(1.0 - std::pow(o.beta2, double(step)));
  AdamStep s;
  s.step_size = float(o.lr / bias_correction1);
  s.b1 = float(o.beta1);
  s.b2 = float(o.beta2);
  s.one_minus_b1 = float(1.0 - o.beta1);
  s.one_minus_b2 = float(1.0 - o.beta2);
  s.wd = float(o.weight_decay);
  s.eps = float(o.eps);
  s.bc2 = float(bias_correction2_sqrt);
  s.decay = float(1.0 - o.lr * o.weight_decay);
  s.decoupled = o.decoupled_weight_decay;
  s.decay_weights = o.weight_decay != 0.0;
  // Element-wise, so the result does not depend on the thread count; blocks of 16 Ki elements.
  constexpr int64_t kBlock = int64_t(1) << 14;
  const int64_t blocks = (n + kBlock - 1) / kBlock;
#pragma omp parallel for schedule(static) num_threads(num_threads()) if (n >= (int64_t(1) << 16))
  for (int64_t b = 0; b < blocks; ++b)
    update_range(p, g, m, v, b * kBlock, std::min(n, (b + 1) * kBlock), s);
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
