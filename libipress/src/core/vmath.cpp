// Activation math as Eigen array expressions so that exp/tanh/erf vectorise; std:: versions
// cost 10-90 ns per element here, which made activations rival the convolutions.
#include "vmath.h"

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <Eigen/Core>
#include <unsupported/Eigen/SpecialFunctions>
#pragma GCC diagnostic pop

namespace ipress::detail {
namespace {

using CMap = Eigen::Map<const Eigen::ArrayXf>;
using Map = Eigen::Map<Eigen::ArrayXf>;
constexpr int64_t kBlock = 256;
using Tmp = Eigen::Array<float, Eigen::Dynamic, 1, 0, kBlock, 1>;  // on the stack

// f(offset, count) over [0, n) in blocks of kBlock, so temporaries stay in registers/L1.
template <class F>
void blocks(int64_t n, F&& f) {
  for (int64_t i = 0; i < n; i += kBlock) f(i, n - i < kBlock ? n - i : kBlock);
}

constexpr float kInvSqrt2 = 0.70710678118654752f;
constexpr float kInvSqrt2Pi = 0.39894228040143268f;

}  // namespace

void vgelu(const float* x, float* y, int64_t n) {
  CMap a(x, n);
  Map(y, n) = 0.5f * a * (1.f + (a * kInvSqrt2).erf());
}

void vgelu_backward(const float* x, const float*, const float* g, float* dx, int64_t n) {
  CMap a(x, n), gr(g, n);
  // d/dx x Phi(x) = Phi(x) + x phi(x)
  Map(dx, n) = gr * (0.5f * (1.f + (a * kInvSqrt2).erf()) + a * kInvSqrt2Pi * (-0.5f * a * a).exp());
}

// mish(x) = x tanh(log(1 + e^x)) = x * m / (m + 2) with m = e^x (e^x + 2): one exp. For x > 20
// the ratio is 1 in float, so clamping the exponent avoids overflow without changing results.
void vmish(const float* x, float* y, int64_t n) {
  blocks(n, [&](int64_t o, int64_t k) {
    CMap a(x + o, k);
    const Tmp e = a.min(20.f).exp();
    const Tmp m = e * (e + 2.f);
    Map(y + o, k) = a * m / (m + 2.f);
  });
}

void vmish_backward(const float* x, const float*, const float* g, float* dx, int64_t n) {
  blocks(n, [&](int64_t o, int64_t k) {
    CMap a(x + o, k), gr(g + o, k);
    const Tmp e = a.min(20.f).exp();
    const Tmp m = e * (e + 2.f);
    const Tmp t = m / (m + 2.f);  // tanh(softplus(x))
    // d/dx = t + x (1 - t^2) sigmoid(x)
    Map(dx + o, k) = gr * (t + a * (1.f - t * t) * (e / (1.f + e)));
  });
}

void vsilu(const float* x, float* y, int64_t n) {
  CMap a(x, n);
  Map(y, n) = a / (1.f + (-a).exp());
}

void vsilu_backward(const float* x, const float*, const float* g, float* dx, int64_t n) {
  blocks(n, [&](int64_t o, int64_t k) {
    CMap a(x + o, k), gr(g + o, k);
    const Tmp s = 1.f / (1.f + (-a).exp());
    Map(dx + o, k) = gr * s * (1.f + a * (1.f - s));
  });
}

void vsigmoid(const float* x, float* y, int64_t n) {
  CMap a(x, n);
  Map(y, n) = 1.f / (1.f + (-a).exp());
}

void vtanh(const float* x, float* y, int64_t n) { Map(y, n) = CMap(x, n).tanh(); }

void vexp(const float* x, float* y, int64_t n) { Map(y, n) = CMap(x, n).exp(); }

}  // namespace ipress::detail
