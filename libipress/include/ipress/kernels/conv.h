#pragma once
// Convolutions (groups = 1) on row-major float32 buffers, PyTorch semantics (cross-correlation,
// zero padding). Forward writes y; backward OVERWRITES dx, dweight, dbias, each of which may be
// nullptr to skip that gradient. bias may be nullptr (no bias). Shapes with a non-positive size
// or an empty output throw ipress::Error. Fast versions use im2col + gemm with OpenMP;
// the _naive twins (kernels/naive.h) are plain single-threaded loops (double accumulation).
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/kernels/setting_scope.h"

namespace ipress::kernels {

/// How stride-1 3x3 convolutions compute (process-wide, like cuDNN's algorithm choice in PyTorch).
/// kWinograd4x4 (the default): Winograd F(4x4, 3x3), 36 multiplications per 4x4 output tile and
/// channel pair instead of 144, where the shape and the batch suit it (at least 512 tile columns;
/// AVX-512 builds), else F(2x2, 3x3) where that suits, else the products. kWinograd2x2: F(2x2, 3x3)
/// alone, 16 multiplications per 2x2 tile instead of 36 (the bits of session 28's builds). Both sum
/// in float32 in another order than the direct products: relative errors about 1e-6 (F(2x2)) and
/// 5e-6 (F(4x4)), against 4e-7 for the products, tested against the double-precision naive
/// convolution. kGemm: the im2col / GEMM products every other convolution uses (the bits of builds
/// before Winograd). Winograd runs only at MatmulPrecision::kHighest; under kMedium every
/// convolution is kGemm's.
enum class ConvAlgorithm { kWinograd4x4, kWinograd2x2, kGemm };
void set_conv_algorithm(ConvAlgorithm algorithm);
ConvAlgorithm conv_algorithm();
/// "winograd-4x4", "winograd-2x2" (or "winograd", its name in session 28's files) or "gemm";
/// anything else throws ipress::Error naming the text.
ConvAlgorithm parse_conv_algorithm(const std::string& text);
const char* to_string(ConvAlgorithm algorithm);

/// Sets the algorithm for its lifetime and restores the previous one (tests, benchmarks).
using ConvAlgorithmScope = SettingScope<ConvAlgorithm, conv_algorithm, set_conv_algorithm>;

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
// (dweight comes from Winograd where conv2d_weight_grad_uses_winograd(s); dx of a stride-1 3x3
// convolution is itself one, and takes it where conv2d_data_grad_uses_winograd(s).)
void conv2d_backward(const Conv2dShape& s, const float* x, const float* weight, const float* dy,
                     float* dx, float* dweight, float* dbias);

/// True when conv2d_forward of s runs Winograd now
/// (conv_algorithm(), the precision, the shape: 3x3, stride 1, no dilation, padding <= 2, >= 16
/// channels in and out, an output wide enough that its tiles take at most 0.6 of the direct
/// products' multiplications, and for F(4x4) a batch of at least 512 tile columns).
bool conv2d_uses_winograd(const Conv2dShape& s);
/// The same for conv2d_backward's weight gradient of s (the forward's condition, and for F(2x2) a
/// batch of at least 512 tile columns: with fewer, its transforms cost more than its products save).
bool conv2d_weight_grad_uses_winograd(const Conv2dShape& s);
/// The same for conv2d_backward's data gradient of s.
bool conv2d_data_grad_uses_winograd(const Conv2dShape& s);
/// The Winograd output tile each of them takes now: 4, 2, or 0 for the GEMM products.
int conv2d_winograd_tile(const Conv2dShape& s);
int conv2d_weight_grad_winograd_tile(const Conv2dShape& s);
int conv2d_data_grad_winograd_tile(const Conv2dShape& s);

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

// Inference with bfloat16 weights (MatmulPrecision::kMedium for convolutions over few output
// positions: the batch-1 1-D U-Net, whose float32 forward is bound by reading its weights). The
// weight is rounded to bfloat16 once (pack_conv1d_weights_bf16), so every later forward reads
// half the bytes; each forward rounds its im2col columns to bfloat16 and sums the products in
// float32 (VDPBF16PS), as the packed kMedium products do. One output's sum runs in a fixed order,
// so results do not depend on the thread count. The packed weights are a copy: they do not follow
// later changes of the float32 weight.
struct Bf16ConvWeights {
  int64_t c_out = 0, c_in = 0, k = 0;
  int64_t depth_padded = 0;       // c_in * k rounded up to 32, zero-filled
  std::vector<uint16_t> values;   // (c_out, depth_padded) bfloat16, round to nearest even
};
/// True when the build has AVX512_BF16 and conv1d_forward_bf16 takes s (output length <= 16).
bool conv1d_bf16_covers(const Conv1dShape& s);
/// weight (Cout, Cin, K) rounded to bfloat16.
Bf16ConvWeights pack_conv1d_weights_bf16(int64_t c_out, int64_t c_in, int64_t k, const float* weight);
/// y (N,Cout,OL) of x (N,Cin,L) with the packed weight; s's channels and kernel must be w's.
/// Precondition: conv1d_bf16_covers(s) (throws ipress::Error otherwise).
void conv1d_forward_bf16(const Conv1dShape& s, const float* x, const Bf16ConvWeights& w,
                         const float* bias, float* y);

/// Throw ipress::Error (naming op) if the shape is invalid or gives an empty output.
void check_shape(const Conv2dShape& s, const char* op);
void check_shape(const Conv1dShape& s, const char* op);
void check_shape(const ConvTranspose1dShape& s, const char* op);

}  // namespace ipress::kernels
