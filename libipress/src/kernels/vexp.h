#pragma once
// Vectorised exp and max over a row (private to libipress/src/kernels): on AVX-512 builds our
// 16-lane exp (~2 ulp, vexp.cpp), else Eigen's packet exp; either way an element's result depends
// only on its value, not on its position or the row's alignment.
#include <cstdint>

namespace ipress::kernels::detail {

/// max of x[0..n), n > 0 (vectorised; exact, so independent of alignment and order).
float max_of(const float* x, int64_t n);

/// y[i] = exp(x[i] - shift) for i < n; returns the sum of y in float. y may alias x.
float exp_shifted(const float* x, int64_t n, float shift, float* y);

}  // namespace ipress::kernels::detail
