#pragma once
// 2-D pooling on (N,C,H,W) float32 buffers, PyTorch semantics with ceil_mode=false.
// Max pooling pads with -inf (pad must be <= kernel/2, as PyTorch requires); the first maximum
// in a window wins and NaN propagates. argmax (N,C,OH,OW) holds the flat index ih*W+iw of the
// maximum inside its H*W plane (may be nullptr in forward when no backward follows).
// Average pooling uses count_include_pad=true (PyTorch default). Backward OVERWRITES dx.
// Invalid shapes throw ipress::Error.
#include <cstdint>

namespace ipress::kernels {

struct Pool2dShape {
  int64_t n, c, h, w, kh, kw, stride_h, stride_w;
  int64_t pad_h = 0, pad_w = 0;
  int64_t out_h() const { return (h + 2 * pad_h - kh) / stride_h + 1; }
  int64_t out_w() const { return (w + 2 * pad_w - kw) / stride_w + 1; }
};

// x (N,C,H,W) -> y (N,C,OH,OW), argmax (N,C,OH,OW)
void max_pool2d_forward(const Pool2dShape& s, const float* x, float* y, int64_t* argmax);
// dy (N,C,OH,OW), argmax -> dx (N,C,H,W)
void max_pool2d_backward(const Pool2dShape& s, const float* dy, const int64_t* argmax, float* dx);
void avg_pool2d_forward(const Pool2dShape& s, const float* x, float* y);
void avg_pool2d_backward(const Pool2dShape& s, const float* dy, float* dx);


/// Throw ipress::Error (naming op) if the shape is invalid.
void check_shape(const Pool2dShape& s, const char* op, bool is_max);

}  // namespace ipress::kernels
