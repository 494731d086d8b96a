#pragma once
// Vectorised exp over a row (private to libipress/src/kernels), through Eigen's packet exp
// (AVX-512/AVX2 polynomial, ~1 ulp), defined in vexp.cpp so Eigen's array code is compiled once.
#include <cstdint>

namespace ipress::kernels::detail {

/// max of x[0..n), n > 0 (vectorised; exact, so independent of alignment and order).
float max_of(const float* x, int64_t n);

/// y[i] = exp(x[i] - shift) for i < n; returns the sum of y in float. y may alias x.
float exp_shifted(const float* x, int64_t n, float shift, float* y);

}  // namespace ipress::kernels::detail
