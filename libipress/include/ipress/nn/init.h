#pragma once
// PyTorch's default initialisations (torch.nn.init), in place, from a seeded ipress::Generator.
// Fans follow torch: fan_in = size(1) * receptive field, fan_out = size(0) * receptive field,
// where receptive field = product of dims 2.. (so a ConvTranspose weight (Cin,Cout,K) has
// fan_in = Cout*K, as in PyTorch). Tensors need >= 2 dims for fans; values are drawn in
// row-major order. Not recorded on the tape.
#include <cstdint>

#include "ipress/base/rng.h"
#include "ipress/core/tensor.h"

namespace ipress::nn::init {

int64_t fan_in(const Tensor& t);
int64_t fan_out(const Tensor& t);

void uniform_(Tensor& t, double lo, double hi, Generator& gen);
void normal_(Tensor& t, double mean, double stddev, Generator& gen);
/// U(-b, b) with b = sqrt(2 / (1 + a^2)) * sqrt(3 / fan_in) (leaky_relu gain, fan_in mode).
/// a = sqrt(5) is what nn.Linear/nn.Conv* use: b = 1/sqrt(fan_in).
void kaiming_uniform_(Tensor& t, double a, Generator& gen);
/// U(-b, b) with b = gain * sqrt(6 / (fan_in + fan_out)).
void xavier_uniform_(Tensor& t, Generator& gen, double gain = 1.0);

}  // namespace ipress::nn::init
