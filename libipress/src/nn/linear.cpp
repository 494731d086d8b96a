#include "ipress/nn/linear.h"

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/core/ops.h"
#include "ipress/nn/init.h"

namespace ipress::nn {

Linear::Linear(const Options& options, Generator& gen) : options_(options) {
  if (options.in_features <= 0 || options.out_features <= 0)
    throw Error("Linear: in_features and out_features must be positive, got " +
                std::to_string(options.in_features) + " and " + std::to_string(options.out_features));
  Tensor w = empty({options.out_features, options.in_features});
  init::kaiming_uniform_(w, std::sqrt(5.0), gen);
  weight = register_parameter("weight", w);
  if (options.bias) {
    const double bound = 1.0 / std::sqrt(double(options.in_features));
    Tensor b = empty({options.out_features});
    init::uniform_(b, -bound, bound, gen);
    bias = register_parameter("bias", b);
  }
}

namespace {

LinearPrecision precision_of(const LinearOptions& o) {
  return o.float32 ? LinearPrecision::kFloat32 : LinearPrecision::kMatmulPrecision;
}

}  // namespace

Tensor Linear::forward(const Tensor& x) { return linear(x, weight, bias, precision_of(options_)); }

Tensor Linear::forward_leading_rows(const Tensor& x, int64_t full_rows) {
  return linear_leading_rows(x, full_rows, weight, bias, precision_of(options_));
}

}  // namespace ipress::nn
