#pragma once
// Softmax and log-softmax over the last dimension of x viewed (R,D), numerically stable (max
// subtracted). Backward takes the forward OUTPUT y and OVERWRITES dx:
//   softmax:     dx = y * (dy - sum(dy * y))
//   log_softmax: dx = dy - exp(y) * sum(dy)
// y may alias x in forward; dx may alias dy in backward.
#include <cstdint>

namespace ipress::kernels {

void softmax_forward(int64_t R, int64_t D, const float* x, float* y);
void softmax_backward(int64_t R, int64_t D, const float* y, const float* dy, float* dx);
void log_softmax_forward(int64_t R, int64_t D, const float* x, float* y);
void log_softmax_backward(int64_t R, int64_t D, const float* y, const float* dy, float* dx);


}  // namespace ipress::kernels
