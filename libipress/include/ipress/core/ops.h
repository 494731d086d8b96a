#pragma once
// Differentiable ops on ipress::Tensor (free functions). Each op checks its inputs and throws
// ipress::Error naming the op and the shapes on misuse (e.g. "add: shapes (2,3) and (4,3) are not
// broadcastable"; any op on an undefined or empty (numel 0) tensor). Outputs are new contiguous
// tensors (reshape/view, squeeze/unsqueeze, flatten and detach share storage with the input).
// Every op records its backward on the tape when needs_grad (core/autograd.h); forward and
// backward of an op sit side by side in one source file under src/core/ops_*.cpp.
// Dims may be negative (counted from the end) wherever an op takes a dim.
#include <array>
#include <cstdint>
#include <vector>

#include "ipress/core/tensor.h"

namespace ipress::kernels {
struct Bf16ConvWeights;
}

namespace ipress {

class Generator;

// ---- elementwise (src/core/ops_elementwise.cpp) ------------------------------------------
// Binary ops broadcast with numpy rules (align trailing dims; extents equal or 1).
Tensor add(const Tensor& a, const Tensor& b);
Tensor sub(const Tensor& a, const Tensor& b);
Tensor mul(const Tensor& a, const Tensor& b);
Tensor div(const Tensor& a, const Tensor& b);
Tensor add(const Tensor& a, float s);
Tensor sub(const Tensor& a, float s);
Tensor rsub(const Tensor& a, float s);  // s - a
Tensor mul(const Tensor& a, float s);
Tensor div(const Tensor& a, float s);
Tensor rdiv(const Tensor& a, float s);  // s / a
Tensor neg(const Tensor& a);
Tensor exp(const Tensor& a);
Tensor log(const Tensor& a);
Tensor sqrt(const Tensor& a);
Tensor pow(const Tensor& a, float exponent);
Tensor sin(const Tensor& a);
Tensor cos(const Tensor& a);
Tensor abs(const Tensor& a);  // gradient 0 at 0 (sign(x))
/// Clamp to [lo, hi]; gradient passes where lo <= x <= hi (as PyTorch).
Tensor clamp(const Tensor& a, float lo, float hi);

inline Tensor operator+(const Tensor& a, const Tensor& b) { return add(a, b); }
inline Tensor operator-(const Tensor& a, const Tensor& b) { return sub(a, b); }
inline Tensor operator*(const Tensor& a, const Tensor& b) { return mul(a, b); }
inline Tensor operator/(const Tensor& a, const Tensor& b) { return div(a, b); }
inline Tensor operator+(const Tensor& a, float s) { return add(a, s); }
inline Tensor operator-(const Tensor& a, float s) { return sub(a, s); }
inline Tensor operator*(const Tensor& a, float s) { return mul(a, s); }
inline Tensor operator/(const Tensor& a, float s) { return div(a, s); }
inline Tensor operator+(float s, const Tensor& a) { return add(a, s); }
inline Tensor operator-(float s, const Tensor& a) { return rsub(a, s); }
inline Tensor operator*(float s, const Tensor& a) { return mul(a, s); }
inline Tensor operator/(float s, const Tensor& a) { return rdiv(a, s); }
inline Tensor operator-(const Tensor& a) { return neg(a); }

// ---- activations (src/core/ops_elementwise.cpp) ------------------------------------------
Tensor relu(const Tensor& x);
Tensor gelu(const Tensor& x);  // exact: x * Phi(x) with erf
Tensor mish(const Tensor& x);  // x * tanh(softplus(x))
Tensor silu(const Tensor& x);  // x * sigmoid(x)
Tensor sigmoid(const Tensor& x);
Tensor tanh(const Tensor& x);
/// log(1 + exp(beta x)) / beta, linear where beta x > threshold (PyTorch defaults).
Tensor softplus(const Tensor& x, float beta = 1.f, float threshold = 20.f);

// ---- shape (src/core/ops_shape.cpp) ------------------------------------------------------
/// Same values in a new shape (one extent may be -1). Shares storage with x.
Tensor reshape(const Tensor& x, const Shape& shape);
inline Tensor view(const Tensor& x, const Shape& shape) { return reshape(x, shape); }
/// Merge dims start_dim..end_dim (inclusive) into one. Shares storage.
Tensor flatten(const Tensor& x, int64_t start_dim = 0, int64_t end_dim = -1);
Tensor unsqueeze(const Tensor& x, int64_t dim);
/// Remove dim (must have extent 1).
Tensor squeeze(const Tensor& x, int64_t dim);
/// Output dim i is input dim dims[i] (materialised copy).
Tensor permute(const Tensor& x, const std::vector<int64_t>& dims);
Tensor transpose(const Tensor& x, int64_t dim0, int64_t dim1);
/// Broadcast to `shape` (numpy rules; materialised). Backward sums over broadcast dims.
Tensor broadcast_to(const Tensor& x, const Shape& shape);
inline Tensor expand(const Tensor& x, const Shape& shape) { return broadcast_to(x, shape); }
/// Join along dim; all other extents must match.
Tensor concat(const std::vector<Tensor>& xs, int64_t dim);
/// Join along a new dim.
Tensor stack(const std::vector<Tensor>& xs, int64_t dim);
/// Elements [start, end) along dim (step 1). Negative start/end count from the end; end is
/// clipped to the extent (python slicing); an empty result throws.
Tensor slice(const Tensor& x, int64_t dim, int64_t start, int64_t end);
/// slice(x, dim, start, start + length).
Tensor narrow(const Tensor& x, int64_t dim, int64_t start, int64_t length);

// ---- reductions (src/core/ops_reduce.cpp) ------------------------------------------------
Tensor sum(const Tensor& x);   // shape ()
Tensor mean(const Tensor& x);  // shape ()
Tensor sum(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim = false);
Tensor mean(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim = false);
/// Maximum over dim (values; gradient flows to the first maximal element).
Tensor max(const Tensor& x, int64_t dim, bool keepdim = false);

// ---- linear algebra (src/core/ops_linalg.cpp) --------------------------------------------
/// a (M,K) @ b (K,N) -> (M,N); a (...,M,K) @ b (...,K,N) with equal leading dims -> (...,M,N);
/// a (...,M,K) @ b (K,N) -> (...,M,N).
Tensor matmul(const Tensor& a, const Tensor& b);
/// How linear's products compute: at kernels::matmul_precision(), or in float32 always (the
/// forward and both gradient products; for layers kept in float32 under --matmul-precision medium).
enum class LinearPrecision { kMatmulPrecision, kFloat32 };
/// x (..., in) @ weight (out, in)^T + bias (out) -> (..., out). bias may be undefined.
Tensor linear(const Tensor& x, const Tensor& weight, const Tensor& bias,
              LinearPrecision precision = LinearPrecision::kMatmulPrecision);
/// linear for x (B, r, in) that holds the first r of each item's full_rows rows, the others
/// being rows whose output gradient is 0 (tokens nothing downstream reads). Everything runs on the
/// r rows alone, and the weight's and the bias's gradients are the bits of linear's over the whole
/// input, not merely its values: the weight's product is summed in the K blocks of B * full_rows
/// rows, each over the stored rows it holds (kernels::gemm_tn_leading_rows), and the bias's sum,
/// rows in order into zero-started doubles, gets exact zeros from the other rows. With
/// r = full_rows it is linear.
Tensor linear_leading_rows(const Tensor& x, int64_t full_rows, const Tensor& weight, const Tensor& bias,
                           LinearPrecision precision = LinearPrecision::kMatmulPrecision);

// ---- convolution and pooling (src/core/ops_conv.cpp, ops_pool.cpp) ---------------------
using Int2 = std::array<int64_t, 2>;  // (h, w)
/// x (N,Cin,H,W), weight (Cout,Cin,KH,KW), bias (Cout) or undefined -> (N,Cout,OH,OW); groups=1.
Tensor conv2d(const Tensor& x, const Tensor& weight, const Tensor& bias, Int2 stride, Int2 padding,
              Int2 dilation = {1, 1});
Tensor conv2d(const Tensor& x, const Tensor& weight, const Tensor& bias, int64_t stride = 1,
              int64_t padding = 0, int64_t dilation = 1);
/// x (N,Cin,L), weight (Cout,Cin,K), bias (Cout) or undefined -> (N,Cout,OL).
Tensor conv1d(const Tensor& x, const Tensor& weight, const Tensor& bias, int64_t stride = 1,
              int64_t padding = 0, int64_t dilation = 1);
/// conv1d with a weight packed in bfloat16 (kernels/conv.h, Bf16ConvWeights) for inference: no
/// autograd record. Returns an undefined Tensor when the kernel does not take the shape (no
/// AVX512_BF16, more than 16 output positions); the caller then runs conv1d.
Tensor conv1d_bf16_weights(const Tensor& x, const kernels::Bf16ConvWeights& weight, const Tensor& bias,
                           int64_t stride = 1, int64_t padding = 0, int64_t dilation = 1);
/// x (N,Cin,L), weight (Cin,Cout,K) (PyTorch layout), bias (Cout) or undefined ->
/// (N,Cout,(L-1)*stride - 2*padding + dilation*(K-1) + output_padding + 1).
Tensor conv_transpose1d(const Tensor& x, const Tensor& weight, const Tensor& bias,
                        int64_t stride = 1, int64_t padding = 0, int64_t output_padding = 0,
                        int64_t dilation = 1);
/// x (N,C,H,W); stride 0 means stride = kernel (PyTorch's default). Padding is -inf.
Tensor max_pool2d(const Tensor& x, int64_t kernel, int64_t stride = 0, int64_t padding = 0);
/// count_include_pad = true (PyTorch default).
Tensor avg_pool2d(const Tensor& x, int64_t kernel, int64_t stride = 0, int64_t padding = 0);
/// x (N,C,H,W) -> (N,C,1,1) mean over H,W (AdaptiveAvgPool2d(1)).
Tensor global_avg_pool2d(const Tensor& x);

// ---- normalisation (src/core/ops_norm.cpp) -----------------------------------------------
/// x (N,C) or (N,C,*). training: normalise with batch statistics and, if running_mean/var are
/// defined, update them in place: r = (1-momentum) r + momentum * stat, with the UNBIASED batch
/// variance for running_var (as PyTorch). eval: normalise with running statistics.
/// gamma/beta (C) may be undefined (no affine). Running stats are never differentiated.
Tensor batch_norm(const Tensor& x, const Tensor& gamma, const Tensor& beta, Tensor running_mean,
                  Tensor running_var, bool training, float momentum = 0.1f, float eps = 1e-5f);
/// x (N,C,*), C divisible by groups; gamma/beta (C) or undefined.
Tensor group_norm(const Tensor& x, int64_t groups, const Tensor& gamma, const Tensor& beta,
                  float eps = 1e-5f);
/// Normalise over the trailing dims given by normalized_shape; gamma/beta of that shape or undefined.
Tensor layer_norm(const Tensor& x, const Shape& normalized_shape, const Tensor& gamma,
                  const Tensor& beta, float eps = 1e-5f);

// ---- softmax, dropout, attention (src/core/ops_softmax.cpp, ops_attention.cpp) -----------
Tensor softmax(const Tensor& x, int64_t dim);
Tensor log_softmax(const Tensor& x, int64_t dim);
/// training: zero each element with probability p and scale survivors by 1/(1-p), mask drawn
/// from gen in row-major order; not training (or p == 0): identity. 0 <= p < 1.
Tensor dropout(const Tensor& x, float p, bool training, Generator& gen);
/// q (...,Lq,D), k (...,Lk,D), v (...,Lk,Dv) with equal leading dims -> (...,Lq,Dv).
/// softmax(q k^T * scale) v; scale <= 0 means 1/sqrt(D). One fused tape node. No mask.
Tensor scaled_dot_product_attention(const Tensor& q, const Tensor& k, const Tensor& v,
                                    float scale = 0.f);
/// The same over num_heads heads laid side by side in the last dim, as a Linear writes them:
/// q (B,Lq,H*D), k (B,Lk,H*D), v (B,Lk,H*Dv) -> (B,Lq,H*Dv), head h on columns [h*D, (h+1)*D).
/// Equal to reshaping to (B,L,H,D), permuting to (B,H,L,D), scaled_dot_product_attention and
/// merging back, without those copies. scale <= 0 means 1/sqrt(D). One fused tape node.
Tensor scaled_dot_product_attention_heads(const Tensor& q, const Tensor& k, const Tensor& v,
                                          int64_t num_heads, float scale = 0.f);
/// features (N,C,H,W) -> (N,C,2) expected (x, y) keypoints in [-1,1]: softmax over H*W per
/// channel, x = linspace(-1,1,W) along width, y = linspace(-1,1,H) along height
/// (robomimic / Diffusion Policy SpatialSoftmax, temperature 1). Flatten to (N,2C) for
/// [x0,y0,x1,y1,...].
Tensor spatial_softmax(const Tensor& features);

// ---- losses (src/core/ops_loss.cpp); targets are constants (no gradient) ---------------
/// mean((pred - target)^2); shapes must be equal.
Tensor mse_loss(const Tensor& pred, const Tensor& target);
/// logits (N,C), targets N class indices in [0,C). Mean over N; with class weights w (C):
/// sum_i w[t_i] * nll_i / sum_i w[t_i] (as PyTorch).
Tensor cross_entropy(const Tensor& logits, const std::vector<int64_t>& targets,
                     const Tensor& class_weights = Tensor());
/// Mean of -[pw * t * log sigmoid(x) + (1 - t) * log(1 - sigmoid(x))]; pos_weight broadcasts
/// over the last dim (C) or is undefined (1).
Tensor bce_with_logits(const Tensor& logits, const Tensor& targets,
                       const Tensor& pos_weight = Tensor());

}  // namespace ipress
