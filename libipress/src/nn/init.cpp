#include "ipress/nn/init.h"

#include <cmath>

#include "ipress/base/error.h"

namespace ipress::nn::init {
namespace {

int64_t receptive_field(const Tensor& t, const char* op) {
  if (t.ndim() < 2)
    throw Error(std::string(op) + ": fans need a tensor with >= 2 dims, got shape " + shape_str(t));
  int64_t r = 1;
  for (int64_t i = 2; i < t.ndim(); ++i) r *= t.dim(i);
  return r;
}

}  // namespace

int64_t fan_in(const Tensor& t) { return t.dim(1) * receptive_field(t, "fan_in"); }
int64_t fan_out(const Tensor& t) { return t.dim(0) * receptive_field(t, "fan_out"); }

void uniform_(Tensor& t, double lo, double hi, Generator& gen) {
  float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) p[i] = float(gen.uniform(lo, hi));
}

void normal_(Tensor& t, double mean, double stddev, Generator& gen) {
  float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) p[i] = float(gen.normal(mean, stddev));
}

void kaiming_uniform_(Tensor& t, double a, Generator& gen) {
  const double gain = std::sqrt(2.0 / (1.0 + a * a));
  const double bound = gain * std::sqrt(3.0 / double(fan_in(t)));
  uniform_(t, -bound, bound, gen);
}

void xavier_uniform_(Tensor& t, Generator& gen, double gain) {
  const double bound = gain * std::sqrt(6.0 / double(fan_in(t) + fan_out(t)));
  uniform_(t, -bound, bound, gen);
}

}  // namespace ipress::nn::init
