// Convolutions and pooling: argument checks, output allocation and tape nodes around the
// kernels in kernels/conv.h and kernels/pool.h.
#include <algorithm>
#include <memory>

#include "ipress/core/ops.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/pool.h"
#include "ops_util.h"

namespace ipress {

using detail::check_input;

namespace {

void check_bias(const char* op, const Tensor& bias, int64_t c_out, const Shape& ws) {
  if (bias.defined() && (bias.ndim() != 1 || bias.numel() != c_out)) {
    throw Error(std::string(op) + ": bias " + bias.shape().str() + " for weight " + ws.str() +
                " (need (" + std::to_string(c_out) + "))");
  }
}

std::string conv_shapes(const Tensor& x, const Tensor& w) {
  return "input " + x.shape().str() + " and weight " + w.shape().str();
}

// Records the tape node of a convolution-like op whose kernel computes all three gradients in one
// backward call: backward(shape, x, w, dy, dx, dw, db) with nullptr for gradients not needed.
template <typename ConvShape, typename Backward>
void record_conv(const char* op, Tensor& out, const Tensor& x, const Tensor& weight,
                 const Tensor& bias, const ConvShape& s, Backward backward) {
  if (!needs_grad({&x, &weight, &bias})) return;
  const bool nx = x.requires_grad(), nw = weight.requires_grad();
  const bool nb = bias.defined() && bias.requires_grad();
  Tensor xs = x.detach(), ws = weight.detach();
  const Shape bs = bias.defined() ? bias.shape() : Shape{};
  record_op(op, out, {x, weight, bias}, [s, xs, ws, bs, nx, nw, nb, backward](const Tensor& g) {
    Tensor gx = nx ? empty(xs.shape()) : Tensor();
    Tensor gw = nw ? empty(ws.shape()) : Tensor();
    Tensor gb = nb ? empty(bs) : Tensor();
    backward(s, xs.data(), ws.data(), g.data(), nx ? gx.data() : nullptr, nw ? gw.data() : nullptr,
             nb ? gb.data() : nullptr);
    return std::vector<Tensor>{gx, gw, gb};
  });
}

}  // namespace

Tensor conv2d(const Tensor& x, const Tensor& weight, const Tensor& bias, Int2 stride,
              Int2 padding, Int2 dilation) {
  check_input("conv2d", x);
  check_input("conv2d", weight, "weight");
  if (x.ndim() != 4 || weight.ndim() != 4 || x.dim(1) != weight.dim(1)) {
    throw Error("conv2d: " + conv_shapes(x, weight) +
                " do not fit (need (N,Cin,H,W) and (Cout,Cin,KH,KW))");
  }
  check_bias("conv2d", bias, weight.dim(0), weight.shape());
  kernels::Conv2dShape s{x.dim(0), x.dim(1), x.dim(2), x.dim(3), weight.dim(0), weight.dim(2),
                         weight.dim(3)};
  s.stride_h = stride[0];
  s.stride_w = stride[1];
  s.pad_h = padding[0];
  s.pad_w = padding[1];
  s.dil_h = dilation[0];
  s.dil_w = dilation[1];
  kernels::check_shape(s, "conv2d");
  Tensor out = empty(Shape{s.n, s.c_out, s.out_h(), s.out_w()});
  kernels::conv2d_forward(s, x.data(), weight.data(), bias.defined() ? bias.data() : nullptr,
                          out.data());
  record_conv("conv2d", out, x, weight, bias, s, kernels::conv2d_backward);
  return out;
}

Tensor conv2d(const Tensor& x, const Tensor& weight, const Tensor& bias, int64_t stride,
              int64_t padding, int64_t dilation) {
  return conv2d(x, weight, bias, Int2{stride, stride}, Int2{padding, padding},
                Int2{dilation, dilation});
}

Tensor conv1d(const Tensor& x, const Tensor& weight, const Tensor& bias, int64_t stride,
              int64_t padding, int64_t dilation) {
  check_input("conv1d", x);
  check_input("conv1d", weight, "weight");
  if (x.ndim() != 3 || weight.ndim() != 3 || x.dim(1) != weight.dim(1)) {
    throw Error("conv1d: " + conv_shapes(x, weight) +
                " do not fit (need (N,Cin,L) and (Cout,Cin,K))");
  }
  check_bias("conv1d", bias, weight.dim(0), weight.shape());
  kernels::Conv1dShape s{x.dim(0), x.dim(1), x.dim(2), weight.dim(0), weight.dim(2)};
  s.stride = stride;
  s.pad = padding;
  s.dil = dilation;
  kernels::check_shape(s, "conv1d");
  Tensor out = empty(Shape{s.n, s.c_out, s.out_l()});
  kernels::conv1d_forward(s, x.data(), weight.data(), bias.defined() ? bias.data() : nullptr,
                          out.data());
  record_conv("conv1d", out, x, weight, bias, s, kernels::conv1d_backward);
  return out;
}

Tensor conv1d_bf16_weights(const Tensor& x, const kernels::Bf16ConvWeights& weight, const Tensor& bias,
                           int64_t stride, int64_t padding, int64_t dilation) {
  check_input("conv1d", x);
  if (x.ndim() != 3 || x.dim(1) != weight.c_in)
    throw Error("conv1d (bfloat16 weights): input " + shape_str(x) + " does not fit the weight (" +
                std::to_string(weight.c_out) + ", " + std::to_string(weight.c_in) + ", " + std::to_string(weight.k) + ")");
  kernels::Conv1dShape s{x.dim(0), x.dim(1), x.dim(2), weight.c_out, weight.k};
  s.stride = stride;
  s.pad = padding;
  s.dil = dilation;
  kernels::check_shape(s, "conv1d");
  if (!kernels::conv1d_bf16_covers(s)) return Tensor();
  if (bias.defined() && (bias.ndim() != 1 || bias.dim(0) != weight.c_out))
    throw Error("conv1d (bfloat16 weights): bias " + shape_str(bias) + " for " + std::to_string(weight.c_out) + " outputs");
  Tensor out = empty(Shape{s.n, s.c_out, s.out_l()});
  kernels::conv1d_forward_bf16(s, x.data(), weight, bias.defined() ? bias.data() : nullptr, out.data());
  return out;
}

Tensor conv_transpose1d(const Tensor& x, const Tensor& weight, const Tensor& bias,
                        int64_t stride, int64_t padding, int64_t output_padding,
                        int64_t dilation) {
  check_input("conv_transpose1d", x);
  check_input("conv_transpose1d", weight, "weight");
  if (x.ndim() != 3 || weight.ndim() != 3 || x.dim(1) != weight.dim(0)) {
    throw Error("conv_transpose1d: " + conv_shapes(x, weight) +
                " do not fit (need (N,Cin,L) and (Cin,Cout,K))");
  }
  check_bias("conv_transpose1d", bias, weight.dim(1), weight.shape());
  kernels::ConvTranspose1dShape s{x.dim(0), x.dim(1), x.dim(2), weight.dim(1), weight.dim(2)};
  s.stride = stride;
  s.pad = padding;
  s.output_pad = output_padding;
  s.dil = dilation;
  kernels::check_shape(s, "conv_transpose1d");
  Tensor out = empty(Shape{s.n, s.c_out, s.out_l()});
  kernels::conv_transpose1d_forward(s, x.data(), weight.data(),
                                    bias.defined() ? bias.data() : nullptr, out.data());
  record_conv("conv_transpose1d", out, x, weight, bias, s, kernels::conv_transpose1d_backward);
  return out;
}

// ---- pooling -------------------------------------------------------------------------------
namespace {

kernels::Pool2dShape pool_shape(const char* op, const Tensor& x, int64_t kernel, int64_t stride,
                                int64_t padding, bool is_max) {
  check_input(op, x);
  if (x.ndim() != 4) throw Error(std::string(op) + ": input " + x.shape().str() + " is not (N,C,H,W)");
  const int64_t st = stride == 0 ? kernel : stride;
  kernels::Pool2dShape s{x.dim(0), x.dim(1), x.dim(2), x.dim(3), kernel, kernel, st, st};
  s.pad_h = padding;
  s.pad_w = padding;
  kernels::check_shape(s, op, is_max);
  return s;
}

}  // namespace

Tensor max_pool2d(const Tensor& x, int64_t kernel, int64_t stride, int64_t padding) {
  const kernels::Pool2dShape s = pool_shape("max_pool2d", x, kernel, stride, padding, true);
  Tensor out = empty(Shape{s.n, s.c, s.out_h(), s.out_w()});
  const bool grad = needs_grad({&x});
  std::shared_ptr<int64_t[]> argmax;
  if (grad) argmax = detail::cached_indices(out.numel());
  kernels::max_pool2d_forward(s, x.data(), out.data(), argmax.get());
  if (grad) {
    const Shape xs = x.shape();
    record_op("max_pool2d", out, {x}, [s, xs, argmax](const Tensor& g) {
      Tensor dx = empty(xs);
      kernels::max_pool2d_backward(s, g.data(), argmax.get(), dx.data());
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

Tensor avg_pool2d(const Tensor& x, int64_t kernel, int64_t stride, int64_t padding) {
  const kernels::Pool2dShape s = pool_shape("avg_pool2d", x, kernel, stride, padding, false);
  Tensor out = empty(Shape{s.n, s.c, s.out_h(), s.out_w()});
  kernels::avg_pool2d_forward(s, x.data(), out.data());
  if (needs_grad({&x})) {
    const Shape xs = x.shape();
    record_op("avg_pool2d", out, {x}, [s, xs](const Tensor& g) {
      Tensor dx = empty(xs);
      kernels::avg_pool2d_backward(s, g.data(), dx.data());
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

Tensor global_avg_pool2d(const Tensor& x) {
  check_input("global_avg_pool2d", x);
  if (x.ndim() != 4) {
    throw Error("global_avg_pool2d: input " + x.shape().str() + " is not (N,C,H,W)");
  }
  const int64_t nc = x.dim(0) * x.dim(1), hw = x.dim(2) * x.dim(3);
  Tensor out = empty(Shape{x.dim(0), x.dim(1), 1, 1});
  const float* px = x.data();
  float* po = out.data();
  detail::parallel_for(nc, std::max<int64_t>(1, detail::kElementwiseGrain / hw),
                       [&](int64_t b, int64_t e) {
                         for (int64_t i = b; i < e; ++i) {
                           double acc = 0;
                           const float* p = px + i * hw;
                           for (int64_t j = 0; j < hw; ++j) acc += p[j];
                           po[i] = static_cast<float>(acc / hw);
                         }
                       });
  if (needs_grad({&x})) {
    const Shape xs = x.shape();
    record_op("global_avg_pool2d", out, {x}, [xs, nc, hw](const Tensor& g) {
      Tensor dx = empty(xs);
      const float* pg = g.data();
      float* pd = dx.data();
      detail::parallel_for(nc, std::max<int64_t>(1, detail::kElementwiseGrain / hw),
                           [&](int64_t b, int64_t e) {
                             for (int64_t i = b; i < e; ++i) {
                               const float v = pg[i] / static_cast<float>(hw);
                               std::fill(pd + i * hw, pd + (i + 1) * hw, v);
                             }
                           });
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

}  // namespace ipress
