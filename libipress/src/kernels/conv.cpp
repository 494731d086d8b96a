// Fast convolutions (to be replaced by im2col + gemm): currently the reference loops.
#include "ipress/kernels/conv.h"

namespace ipress::kernels {

void conv2d_forward(const Conv2dShape& s, const float* x, const float* w, const float* b, float* y) {
  conv2d_forward_naive(s, x, w, b, y);
}
void conv2d_backward(const Conv2dShape& s, const float* x, const float* w, const float* dy,
                     float* dx, float* dw, float* db) {
  conv2d_backward_naive(s, x, w, dy, dx, dw, db);
}
void conv1d_forward(const Conv1dShape& s, const float* x, const float* w, const float* b, float* y) {
  conv1d_forward_naive(s, x, w, b, y);
}
void conv1d_backward(const Conv1dShape& s, const float* x, const float* w, const float* dy,
                     float* dx, float* dw, float* db) {
  conv1d_backward_naive(s, x, w, dy, dx, dw, db);
}
void conv_transpose1d_forward(const ConvTranspose1dShape& s, const float* x, const float* w,
                              const float* b, float* y) {
  conv_transpose1d_forward_naive(s, x, w, b, y);
}
void conv_transpose1d_backward(const ConvTranspose1dShape& s, const float* x, const float* w,
                               const float* dy, float* dx, float* dw, float* db) {
  conv_transpose1d_backward_naive(s, x, w, dy, dx, dw, db);
}

}  // namespace ipress::kernels
