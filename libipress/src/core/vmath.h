#pragma once
// Vectorised activation math on contiguous rows (private to src/core), through Eigen's packet
// exp / tanh / erf (AVX-512/AVX2 polynomials, a few ulp). Forward: y = f(x). Backward:
// dx = f'(x) * g, given x, the forward output y and the incoming gradient g. n elements.
#include <cstdint>

namespace ipress::detail {

void vgelu(const float* x, float* y, int64_t n);
void vgelu_backward(const float* x, const float* y, const float* g, float* dx, int64_t n);
void vmish(const float* x, float* y, int64_t n);
void vmish_backward(const float* x, const float* y, const float* g, float* dx, int64_t n);
void vsilu(const float* x, float* y, int64_t n);
void vsilu_backward(const float* x, const float* y, const float* g, float* dx, int64_t n);
void vsigmoid(const float* x, float* y, int64_t n);
void vtanh(const float* x, float* y, int64_t n);
void vexp(const float* x, float* y, int64_t n);

}  // namespace ipress::detail
