#pragma once
// Convolutions (groups = 1) on row-major float32 buffers, PyTorch semantics (cross-correlation,
// zero padding). Forward writes y; backward OVERWRITES dx, dweight, dbias, each of which may be
// nullptr to skip that gradient. bias may be nullptr (no bias). Shapes with a non-positive size
// or an empty output throw ipress::Error. Fast versions use im2col + gemm with OpenMP;
// the _naive twins (kernels/naive.h) are plain single-threaded loops (double accumulation).
#include <cstdint>

namespace ipress::kernels {

struct Conv2dShape {
  int64_t n, c_in, h, w, c_out, kh, kw;
  int64_t stride_h = 1, stride_w = 1, pad_h = 0, pad_w = 0, dil_h = 1, dil_w = 1;
  int64_t out_h() const { return (h + 2 * pad_h - dil_h * (kh - 1) - 1) / stride_h + 1; }
  int64_t out_w() const { return (w + 2 * pad_w - dil_w * (kw - 1) - 1) / stride_w + 1; }
};

// x (N,Cin,H,W), weight (Cout,Cin,KH,KW), bias (Cout) or nullptr -> y (N,Cout,OH,OW)
void conv2d_forward(const Conv2dShape& s, const float* x, const float* weight, const float* bias,
                    float* y);
// dy (N,Cout,OH,OW) -> dx (N,Cin,H,W), dweight (Cout,Cin,KH,KW), dbias (Cout)
void conv2d_backward(const Conv2dShape& s, const float* x, const float* weight, const float* dy,
                     float* dx, float* dweight, float* dbias);

struct Conv1dShape {
  int64_t n, c_in, l, c_out, k;
  int64_t stride = 1, pad = 0, dil = 1;
  int64_t out_l() const { return (l + 2 * pad - dil * (k - 1) - 1) / stride + 1; }
};

// x (N,Cin,L), weight (Cout,Cin,K), bias (Cout) or nullptr -> y (N,Cout,OL)
void conv1d_forward(const Conv1dShape& s, const float* x, const float* weight, const float* bias,
                    float* y);
// dy (N,Cout,OL) -> dx (N,Cin,L), dweight (Cout,Cin,K), dbias (Cout)
void conv1d_backward(const Conv1dShape& s, const float* x, const float* weight, const float* dy,
                     float* dx, float* dweight, float* dbias);

struct ConvTranspose1dShape {
  int64_t n, c_in, l, c_out, k;
  int64_t stride = 1, pad = 0, output_pad = 0, dil = 1;
  int64_t out_l() const { return (l - 1) * stride - 2 * pad + dil * (k - 1) + output_pad + 1; }
};

// x (N,Cin,L), weight (Cin,Cout,K) (PyTorch layout), bias (Cout) or nullptr -> y (N,Cout,OL)
// y[n,co,l*stride - pad + k*dil] += x[n,ci,l] * weight[ci,co,k].
// output_pad must be < stride or < dil (as PyTorch requires).
void conv_transpose1d_forward(const ConvTranspose1dShape& s, const float* x, const float* weight,
                              const float* bias, float* y);
// dy (N,Cout,OL) -> dx (N,Cin,L), dweight (Cin,Cout,K), dbias (Cout)
void conv_transpose1d_backward(const ConvTranspose1dShape& s, const float* x,
                               const float* weight, const float* dy, float* dx, float* dweight,
                               float* dbias);

/// Throw ipress::Error (naming op) if the shape is invalid or gives an empty output.
void check_shape(const Conv2dShape& s, const char* op);
void check_shape(const Conv1dShape& s, const char* op);
void check_shape(const ConvTranspose1dShape& s, const char* op);

}  // namespace ipress::kernels
