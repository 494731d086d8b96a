#pragma once
// Helpers for golden tests: load fixture tensors (tests/fixtures/*.safetensors written by
// scripts/golden/*.py) as ipress::Tensor and compare with an element-wise tolerance
// |a - ref| <= atol + rtol * |ref| (reports the worst element).
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "ipress/core/tensor.h"
#include "ipress/io/safetensors.h"

namespace golden {

inline ipress::io::SafetensorsFile load_fixture(const std::string& file) {
  return ipress::io::read_safetensors(std::string(IPRESS_FIXTURES_DIR) + "/" + file);
}

inline ipress::Tensor tensor(const ipress::io::SafetensorsFile& f, const std::string& name) {
  ipress::io::FloatArray a = f.get_f32(name);
  return ipress::from_vector(a.values, ipress::Shape(a.shape));
}

inline ::testing::AssertionResult all_close(const ipress::Tensor& a, const ipress::Tensor& ref,
                                            double rtol, double atol) {
  if (!a.defined()) return ::testing::AssertionFailure() << "tensor is undefined";
  if (a.shape() != ref.shape())
    return ::testing::AssertionFailure() << "shape " << a.shape().str() << " != " << ref.shape().str();
  const float* x = a.data();
  const float* r = ref.data();
  int64_t worst = -1;
  double worst_excess = 0.0;
  for (int64_t i = 0; i < a.numel(); ++i) {
    const double err = std::fabs(double(x[i]) - double(r[i]));
    const double excess = err - (atol + rtol * std::fabs(double(r[i])));
    if (!(excess <= 0.0) && (worst < 0 || excess > worst_excess || std::isnan(err))) {
      worst = i;
      worst_excess = std::isnan(err) ? INFINITY : excess;
    }
  }
  if (worst < 0) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "element " << worst << ": " << x[worst] << " vs reference "
                                       << r[worst] << " (rtol " << rtol << ", atol " << atol << ")";
}

}  // namespace golden
