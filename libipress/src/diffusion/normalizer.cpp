#include "ipress/diffusion/normalizer.h"

#include <algorithm>
#include <limits>

#include "ipress/base/error.h"

namespace ipress::diffusion {

LinearNormalizer::LinearNormalizer(std::vector<float> scale, std::vector<float> offset)
    : scale_(std::move(scale)), offset_(std::move(offset)) {
  if (scale_.empty() || scale_.size() != offset_.size())
    throw Error("LinearNormalizer: scale (" + std::to_string(scale_.size()) + ") and offset (" +
                std::to_string(offset_.size()) + ") must be non-empty and of equal size");
  for (float s : scale_)
    if (s == 0.f) throw Error("LinearNormalizer: scale has a zero entry");
}

LinearNormalizer LinearNormalizer::fit(const float* data, int64_t rows, int64_t dim, double range_eps) {
  if (rows <= 0 || dim <= 0)
    throw Error("LinearNormalizer::fit: need at least one row and one feature, got " + std::to_string(rows) +
                " x " + std::to_string(dim));
  std::vector<double> lo(dim, std::numeric_limits<double>::infinity()), hi(dim, -std::numeric_limits<double>::infinity());
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t d = 0; d < dim; ++d) {
      const double v = data[r * dim + d];
      lo[d] = std::min(lo[d], v);
      hi[d] = std::max(hi[d], v);
    }
  std::vector<float> scale(dim), offset(dim);
  LinearNormalizer n;
  for (int64_t d = 0; d < dim; ++d) {
    const double range = hi[d] - lo[d];
    if (range < range_eps) {
      scale[d] = 1.f;
      offset[d] = float(-lo[d]);
    } else {
      const double s = 2.0 / range;
      scale[d] = float(s);
      offset[d] = float(-1.0 - s * lo[d]);
    }
    n.min_.push_back(float(lo[d]));
    n.max_.push_back(float(hi[d]));
  }
  n.scale_ = std::move(scale);
  n.offset_ = std::move(offset);
  return n;
}

namespace {
void check_dim(const Tensor& x, int64_t dim, const char* who) {
  if (!x.defined() || x.ndim() < 1 || x.dim(-1) != dim)
    throw Error(std::string("LinearNormalizer::") + who + ": expected (..., " + std::to_string(dim) + "), got " +
                shape_str(x));
}
}  // namespace

Tensor LinearNormalizer::normalize(const Tensor& x) const {
  check_dim(x, dim(), "normalize");
  Tensor out = x.clone();
  normalize_inplace(out.data(), out.numel() / dim());
  return out;
}

void LinearNormalizer::normalize_inplace(float* x, int64_t rows) const {
  const int64_t d = dim();
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t k = 0; k < d; ++k) x[r * d + k] = x[r * d + k] * scale_[k] + offset_[k];
}

Tensor LinearNormalizer::unnormalize(const Tensor& y) const {
  check_dim(y, dim(), "unnormalize");
  Tensor out = y.clone();
  const int64_t d = dim();
  float* p = out.data();
  for (int64_t i = 0; i < out.numel(); ++i) p[i] = (p[i] - offset_[i % d]) / scale_[i % d];
  return out;
}

void LinearNormalizer::save(io::SafetensorsFile& file, const std::string& prefix) const {
  if (empty()) throw Error("LinearNormalizer::save: '" + prefix + "' is not fitted");
  file.add_f32(prefix + ".scale", {dim()}, scale_);
  file.add_f32(prefix + ".offset", {dim()}, offset_);
  if (!min_.empty()) {
    file.add_f32(prefix + ".input_min", {dim()}, min_);
    file.add_f32(prefix + ".input_max", {dim()}, max_);
  }
}

LinearNormalizer LinearNormalizer::load(const io::SafetensorsFile& file, const std::string& prefix) {
  LinearNormalizer n(file.get_f32(prefix + ".scale").values, file.get_f32(prefix + ".offset").values);
  if (file.contains(prefix + ".input_min")) {
    n.min_ = file.get_f32(prefix + ".input_min").values;
    n.max_ = file.get_f32(prefix + ".input_max").values;
  }
  return n;
}

}  // namespace ipress::diffusion
