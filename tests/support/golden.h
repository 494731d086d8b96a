#pragma once
// Helpers for golden tests: load fixture tensors (tests/fixtures/*.safetensors written by
// scripts/golden/*.py) as ipress::Tensor and compare with an element-wise tolerance
// |a - ref| <= atol + rtol * |ref| (reports the worst element).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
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

/// Closed-form fixture weights, identical to scripts/golden/closed_form.py (see its docstring):
/// model fixtures store no weights; both sides generate them from the tensor's name.
inline uint64_t fnv1a64(const std::string& s) {
  uint64_t h = 0xCBF29CE484222325ull;
  for (unsigned char c : s) h = (h ^ c) * 0x100000001B3ull;
  return h;
}

inline ipress::Tensor closed_form(const std::string& name, const ipress::Shape& shape, double scale,
                                  double offset) {
  ipress::Tensor t = ipress::empty(shape);
  float* p = t.data();
  const uint64_t seed = fnv1a64(name);
  for (int64_t i = 0; i < t.numel(); ++i) {
    uint64_t z = seed + uint64_t(i + 1) * 0x9E3779B97F4A7C15ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z = z ^ (z >> 31);
    const double u = double(z >> 40) * 0x1p-24;
    p[i] = float(offset + scale * (2.0 * u - 1.0));
  }
  return t;
}

}  // namespace golden
