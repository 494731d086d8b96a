// Elementwise arithmetic with numpy broadcasting, and unary math. Forward and backward of each
// op side by side. Backward functions run under NoGradGuard and reuse the ops themselves.
#include <algorithm>
#include <cmath>

#include "ipress/core/ops.h"
#include "ops_util.h"
#include "vmath.h"

namespace ipress {
namespace {

using detail::check_input;
using detail::parallel_for;
using detail::sum_to;
constexpr int64_t kGrain = detail::kElementwiseGrain;

// out = f(a, b) elementwise with broadcasting.
template <class F>
Tensor binary_forward(const char* op, const Tensor& a, const Tensor& b, F f) {
  check_input(op, a, "first input");
  check_input(op, b, "second input");
  const Shape& sa = a.shape();
  const Shape& sb = b.shape();
  const float* pa = a.data();
  const float* pb = b.data();
  if (sa == sb) {
    Tensor out = empty(sa);
    float* po = out.data();
    parallel_for(out.numel(), kGrain, [&](int64_t s, int64_t e) {
      for (int64_t i = s; i < e; ++i) po[i] = f(pa[i], pb[i]);
    });
    return out;
  }
  const Shape so = detail::broadcast_shapes(op, sa, sb);
  Tensor out = empty(so);
  float* po = out.data();
  if (b.numel() == 1 && so == sa) {
    const float vb = pb[0];
    parallel_for(out.numel(), kGrain, [&](int64_t s, int64_t e) {
      for (int64_t i = s; i < e; ++i) po[i] = f(pa[i], vb);
    });
    return out;
  }
  if (a.numel() == 1 && so == sb) {
    const float va = pa[0];
    parallel_for(out.numel(), kGrain, [&](int64_t s, int64_t e) {
      for (int64_t i = s; i < e; ++i) po[i] = f(va, pb[i]);
    });
    return out;
  }
  int64_t st_a[kMaxDims], st_b[kMaxDims];
  detail::broadcast_strides(sa, so, st_a);
  detail::broadcast_strides(sb, so, st_b);
  const int64_t nd = so.size();
  const int64_t len = so[nd - 1];
  const int64_t rows = so.numel() / len;
  const int64_t ia = st_a[nd - 1], ib = st_b[nd - 1];
  parallel_for(rows, std::max<int64_t>(1, kGrain / len), [&](int64_t r0, int64_t r1) {
    for (int64_t row = r0; row < r1; ++row) {
      int64_t rem = row, off_a = 0, off_b = 0;
      for (int64_t d = nd - 2; d >= 0; --d) {
        const int64_t i = rem % so[d];
        rem /= so[d];
        off_a += i * st_a[d];
        off_b += i * st_b[d];
      }
      const float* ra = pa + off_a;
      const float* rb = pb + off_b;
      float* ro = po + row * len;
      for (int64_t i = 0; i < len; ++i) ro[i] = f(ra[i * ia], rb[i * ib]);
    }
  });
  return out;
}

// out = f(x) elementwise; backward dx = df(x, y, g) elementwise.
template <class F, class DF>
Tensor unary_op(const char* op, const Tensor& x, F f, DF df) {
  check_input(op, x);
  Tensor out = empty(x.shape());
  const float* px = x.data();
  float* po = out.data();
  parallel_for(x.numel(), kGrain, [&](int64_t s, int64_t e) {
    for (int64_t i = s; i < e; ++i) po[i] = f(px[i]);
  });
  if (needs_grad({&x})) {
    Tensor xs = x.detach(), ys = out.detach();
    record_op(op, out, {x}, [xs, ys, df](const Tensor& g) {
      Tensor dx = empty(xs.shape());
      const float* px = xs.data();
      const float* py = ys.data();
      const float* pg = g.data();
      float* pd = dx.data();
      parallel_for(xs.numel(), kGrain, [&](int64_t s, int64_t e) {
        for (int64_t i = s; i < e; ++i) pd[i] = df(px[i], py[i], pg[i]);
      });
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

// Like unary_op, with vectorised row functions fwd(x, y, n) and bwd(x, y, g, dx, n).
template <class F, class DF>
Tensor unary_vec_op(const char* op, const Tensor& x, F fwd, DF bwd) {
  check_input(op, x);
  Tensor out = empty(x.shape());
  const float* px = x.data();
  float* po = out.data();
  parallel_for(x.numel(), kGrain, [&](int64_t s, int64_t e) { fwd(px + s, po + s, e - s); });
  if (needs_grad({&x})) {
    Tensor xs = x.detach(), ys = out.detach();
    record_op(op, out, {x}, [xs, ys, bwd](const Tensor& g) {
      Tensor dx = empty(xs.shape());
      const float* px = xs.data();
      const float* py = ys.data();
      const float* pg = g.data();
      float* pd = dx.data();
      parallel_for(xs.numel(), kGrain,
                   [&](int64_t s, int64_t e) { bwd(px + s, py + s, pg + s, pd + s, e - s); });
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

void sigmoid_backward(const float*, const float* y, const float* g, float* dx, int64_t n) {
  for (int64_t i = 0; i < n; ++i) dx[i] = g[i] * y[i] * (1.f - y[i]);
}
void tanh_backward(const float*, const float* y, const float* g, float* dx, int64_t n) {
  for (int64_t i = 0; i < n; ++i) dx[i] = g[i] * (1.f - y[i] * y[i]);
}
void exp_backward(const float*, const float* y, const float* g, float* dx, int64_t n) {
  for (int64_t i = 0; i < n; ++i) dx[i] = g[i] * y[i];
}

}  // namespace

// ---- binary ------------------------------------------------------------------------------
Tensor add(const Tensor& a, const Tensor& b) {
  Tensor out = binary_forward("add", a, b, [](float x, float y) { return x + y; });
  if (needs_grad({&a, &b})) {
    const Shape sa = a.shape(), sb = b.shape();
    record_op("add", out, {a, b}, [sa, sb](const Tensor& g) {
      return std::vector<Tensor>{sum_to(g, sa), sum_to(g, sb)};
    });
  }
  return out;
}

Tensor sub(const Tensor& a, const Tensor& b) {
  Tensor out = binary_forward("sub", a, b, [](float x, float y) { return x - y; });
  if (needs_grad({&a, &b})) {
    const Shape sa = a.shape(), sb = b.shape();
    const bool need_b = b.requires_grad();
    record_op("sub", out, {a, b}, [sa, sb, need_b](const Tensor& g) {
      return std::vector<Tensor>{sum_to(g, sa), need_b ? neg(sum_to(g, sb)) : Tensor()};
    });
  }
  return out;
}

Tensor mul(const Tensor& a, const Tensor& b) {
  Tensor out = binary_forward("mul", a, b, [](float x, float y) { return x * y; });
  if (needs_grad({&a, &b})) {
    const bool need_a = a.requires_grad(), need_b = b.requires_grad();
    Tensor as = a.detach(), bs = b.detach();
    record_op("mul", out, {a, b}, [as, bs, need_a, need_b](const Tensor& g) {
      return std::vector<Tensor>{need_a ? sum_to(mul(g, bs), as.shape()) : Tensor(),
                                 need_b ? sum_to(mul(g, as), bs.shape()) : Tensor()};
    });
  }
  return out;
}

Tensor div(const Tensor& a, const Tensor& b) {
  Tensor out = binary_forward("div", a, b, [](float x, float y) { return x / y; });
  if (needs_grad({&a, &b})) {
    const bool need_a = a.requires_grad(), need_b = b.requires_grad();
    Tensor as = a.detach(), bs = b.detach(), ys = out.detach();
    record_op("div", out, {a, b}, [as, bs, ys, need_a, need_b](const Tensor& g) {
      // d(a/b)/da = 1/b ; d(a/b)/db = -(a/b)/b
      Tensor ga = need_a ? sum_to(div(g, bs), as.shape()) : Tensor();
      Tensor gb = need_b ? sum_to(neg(div(mul(g, ys), bs)), bs.shape()) : Tensor();
      return std::vector<Tensor>{ga, gb};
    });
  }
  return out;
}

// ---- with a scalar -------------------------------------------------------------------------
Tensor add(const Tensor& a, float s) {
  return unary_op("add_scalar", a, [s](float x) { return x + s; },
                  [](float, float, float g) { return g; });
}
Tensor sub(const Tensor& a, float s) { return add(a, -s); }
Tensor rsub(const Tensor& a, float s) {
  return unary_op("rsub_scalar", a, [s](float x) { return s - x; },
                  [](float, float, float g) { return -g; });
}
Tensor mul(const Tensor& a, float s) {
  return unary_op("mul_scalar", a, [s](float x) { return x * s; },
                  [s](float, float, float g) { return g * s; });
}
Tensor div(const Tensor& a, float s) {
  return unary_op("div_scalar", a, [s](float x) { return x / s; },
                  [s](float, float, float g) { return g / s; });
}
Tensor rdiv(const Tensor& a, float s) {
  return unary_op("rdiv_scalar", a, [s](float x) { return s / x; },
                  [](float x, float y, float g) { return -g * y / x; });
}

// ---- unary math ------------------------------------------------------------------------------
Tensor neg(const Tensor& a) {
  return unary_op("neg", a, [](float x) { return -x; }, [](float, float, float g) { return -g; });
}
Tensor exp(const Tensor& a) {
  return unary_vec_op("exp", a, detail::vexp, exp_backward);
}
Tensor log(const Tensor& a) {
  return unary_op("log", a, [](float x) { return std::log(x); },
                  [](float x, float, float g) { return g / x; });
}
Tensor sqrt(const Tensor& a) {
  return unary_op("sqrt", a, [](float x) { return std::sqrt(x); },
                  [](float, float y, float g) { return g * 0.5f / y; });
}
Tensor pow(const Tensor& a, float p) {
  return unary_op("pow", a, [p](float x) { return std::pow(x, p); },
                  [p](float x, float, float g) { return g * p * std::pow(x, p - 1.f); });
}
Tensor sin(const Tensor& a) {
  return unary_op("sin", a, [](float x) { return std::sin(x); },
                  [](float x, float, float g) { return g * std::cos(x); });
}
Tensor cos(const Tensor& a) {
  return unary_op("cos", a, [](float x) { return std::cos(x); },
                  [](float x, float, float g) { return -g * std::sin(x); });
}
Tensor abs(const Tensor& a) {
  return unary_op("abs", a, [](float x) { return std::fabs(x); },
                  [](float x, float, float g) { return x > 0 ? g : (x < 0 ? -g : 0.f); });
}
Tensor clamp(const Tensor& a, float lo, float hi) {
  if (!(lo <= hi)) {
    throw Error("clamp: lo (" + std::to_string(lo) + ") > hi (" + std::to_string(hi) + ")");
  }
  return unary_op("clamp", a, [lo, hi](float x) { return std::min(std::max(x, lo), hi); },
                  [lo, hi](float x, float, float g) { return (x >= lo && x <= hi) ? g : 0.f; });
}

// ---- activations ---------------------------------------------------------------------------
Tensor relu(const Tensor& x) {
  return unary_op("relu", x, [](float v) { return v > 0.f ? v : 0.f; },
                  [](float v, float, float g) { return v > 0.f ? g : 0.f; });
}

Tensor gelu(const Tensor& x) {
  return unary_vec_op("gelu", x, detail::vgelu, detail::vgelu_backward);
}

namespace {
inline float sigmoid1(float v) {
  return v >= 0 ? 1.f / (1.f + std::exp(-v)) : std::exp(v) / (1.f + std::exp(v));
}
}  // namespace

Tensor mish(const Tensor& x) {
  return unary_vec_op("mish", x, detail::vmish, detail::vmish_backward);
}

Tensor silu(const Tensor& x) {
  return unary_vec_op("silu", x, detail::vsilu, detail::vsilu_backward);
}

Tensor sigmoid(const Tensor& x) {
  return unary_vec_op("sigmoid", x, detail::vsigmoid, sigmoid_backward);
}

Tensor tanh(const Tensor& x) {
  return unary_vec_op("tanh", x, detail::vtanh, tanh_backward);
}

Tensor softplus(const Tensor& x, float beta, float threshold) {
  if (!(beta > 0.f)) throw Error("softplus: beta must be > 0, got " + std::to_string(beta));
  return unary_op(
      "softplus", x,
      [beta, threshold](float v) {
        return v * beta > threshold ? v : std::log1p(std::exp(v * beta)) / beta;
      },
      [beta, threshold](float v, float, float g) {
        return v * beta > threshold ? g : g * sigmoid1(v * beta);
      });
}

}  // namespace ipress
