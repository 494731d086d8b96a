#include "ipress/nn/conv.h"

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"
#include "ipress/nn/init.h"

namespace ipress::nn {
namespace {

void require(bool ok, const std::string& layer, const std::string& what) {
  if (!ok) throw Error(layer + ": " + what);
}

// weight kaiming_uniform(a=sqrt(5)); bias U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
void default_init(Tensor& weight, Tensor& bias, Generator& gen) {
  init::kaiming_uniform_(weight, std::sqrt(5.0), gen);
  if (bias.defined()) {
    const double bound = 1.0 / std::sqrt(double(init::fan_in(weight)));
    init::uniform_(bias, -bound, bound, gen);
  }
}

}  // namespace

Conv1d::Conv1d(const Options& o, Generator& gen) : options_(o) {
  require(o.in_channels > 0 && o.out_channels > 0 && o.kernel_size > 0, "Conv1d",
          "channels and kernel_size must be positive");
  require(o.stride > 0 && o.dilation > 0 && o.padding >= 0, "Conv1d",
          "stride and dilation must be positive and padding non-negative");
  Tensor w = empty({o.out_channels, o.in_channels, o.kernel_size});
  Tensor b = o.bias ? empty({o.out_channels}) : Tensor();
  default_init(w, b, gen);
  weight = register_parameter("weight", w);
  if (o.bias) bias = register_parameter("bias", b);
}

Tensor Conv1d::forward(const Tensor& x) {
  if (bf16_ && !grad_enabled() && kernels::bf16_matmul_active()) {
    Tensor y = conv1d_bf16_weights(x, *bf16_, bias, options_.stride, options_.padding, options_.dilation);
    if (y.defined()) return y;
  }
  return conv1d(x, weight, bias, options_.stride, options_.padding, options_.dilation);
}

void Conv1d::prepare_bf16_inference() {
  bf16_ = std::make_shared<const kernels::Bf16ConvWeights>(kernels::pack_conv1d_weights_bf16(
      options_.out_channels, options_.in_channels, options_.kernel_size, weight.data()));
}

int prepare_bf16_inference(Module& m) {
  int n = 0;
  if (auto* c = dynamic_cast<Conv1d*>(&m)) {
    c->prepare_bf16_inference();
    ++n;
  }
  for (auto& [name, child] : m.named_children()) n += prepare_bf16_inference(*child);
  return n;
}

Conv2d::Conv2d(const Options& o, Generator& gen) : options_(o) {
  require(o.in_channels > 0 && o.out_channels > 0 && o.kernel_size[0] > 0 && o.kernel_size[1] > 0,
          "Conv2d", "channels and kernel_size must be positive");
  require(o.stride[0] > 0 && o.stride[1] > 0 && o.dilation[0] > 0 && o.dilation[1] > 0 &&
              o.padding[0] >= 0 && o.padding[1] >= 0,
          "Conv2d", "stride and dilation must be positive and padding non-negative");
  Tensor w = empty({o.out_channels, o.in_channels, o.kernel_size[0], o.kernel_size[1]});
  Tensor b = o.bias ? empty({o.out_channels}) : Tensor();
  default_init(w, b, gen);
  weight = register_parameter("weight", w);
  if (o.bias) bias = register_parameter("bias", b);
}

Tensor Conv2d::forward(const Tensor& x) {
  return conv2d(x, weight, bias, options_.stride, options_.padding, options_.dilation);
}

ConvTranspose1d::ConvTranspose1d(const Options& o, Generator& gen) : options_(o) {
  require(o.in_channels > 0 && o.out_channels > 0 && o.kernel_size > 0, "ConvTranspose1d",
          "channels and kernel_size must be positive");
  require(o.stride > 0 && o.dilation > 0 && o.padding >= 0 && o.output_padding >= 0, "ConvTranspose1d",
          "stride and dilation must be positive, padding and output_padding non-negative");
  require(o.output_padding < o.stride || o.output_padding < o.dilation, "ConvTranspose1d",
          "output_padding must be smaller than stride or dilation");
  Tensor w = empty({o.in_channels, o.out_channels, o.kernel_size});
  Tensor b = o.bias ? empty({o.out_channels}) : Tensor();
  default_init(w, b, gen);
  weight = register_parameter("weight", w);
  if (o.bias) bias = register_parameter("bias", b);
}

Tensor ConvTranspose1d::forward(const Tensor& x) {
  return conv_transpose1d(x, weight, bias, options_.stride, options_.padding, options_.output_padding,
                          options_.dilation);
}

}  // namespace ipress::nn
