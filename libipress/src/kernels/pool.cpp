// Fast pooling (to be replaced): currently the reference loops.
#include "ipress/kernels/pool.h"

namespace ipress::kernels {
void max_pool2d_forward(const Pool2dShape& s, const float* x, float* y, int64_t* am) {
  max_pool2d_forward_naive(s, x, y, am);
}
void max_pool2d_backward(const Pool2dShape& s, const float* dy, const int64_t* am, float* dx) {
  max_pool2d_backward_naive(s, dy, am, dx);
}
void avg_pool2d_forward(const Pool2dShape& s, const float* x, float* y) {
  avg_pool2d_forward_naive(s, x, y);
}
void avg_pool2d_backward(const Pool2dShape& s, const float* dy, float* dx) {
  avg_pool2d_backward_naive(s, dy, dx);
}
}  // namespace ipress::kernels
