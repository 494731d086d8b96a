// Fast softmax (to be replaced): currently the reference loops.
#include "ipress/kernels/softmax.h"

namespace ipress::kernels {
void softmax_forward(int64_t R, int64_t D, const float* x, float* y) {
  softmax_forward_naive(R, D, x, y);
}
void softmax_backward(int64_t R, int64_t D, const float* y, const float* dy, float* dx) {
  softmax_backward_naive(R, D, y, dy, dx);
}
void log_softmax_forward(int64_t R, int64_t D, const float* x, float* y) {
  log_softmax_forward_naive(R, D, x, y);
}
void log_softmax_backward(int64_t R, int64_t D, const float* y, const float* dy, float* dx) {
  log_softmax_backward_naive(R, D, y, dy, dx);
}
}  // namespace ipress::kernels
