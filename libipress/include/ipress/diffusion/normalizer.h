#pragma once
// LinearNormalizer of Diffusion Policy ("limits" mode, output range [-1, 1]), per feature (last
// dim): y = x * scale + offset, x = (y - offset) / scale, fitted on all rows of the data:
//   scale = 2 / (max - min), offset = -1 - scale * min; a feature with max - min < range_eps
//   (1e-4) gets scale 1 and offset -min (it maps to 0).
// Statistics are computed in double and stored as float32. Stored in checkpoints as
// "<prefix>.scale" and "<prefix>.offset" (plus input_min / input_max for inspection).
// Feature-count mismatches and empty data throw ipress::Error naming the normaliser.
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/core/tensor.h"
#include "ipress/io/safetensors.h"

namespace ipress::diffusion {

class LinearNormalizer {
 public:
  LinearNormalizer() = default;
  /// From explicit parameters (sizes equal and non-zero; scale entries non-zero).
  LinearNormalizer(std::vector<float> scale, std::vector<float> offset);
  /// Fits on `rows` rows of `dim` features (row-major).
  static LinearNormalizer fit(const float* data, int64_t rows, int64_t dim, double range_eps = 1e-4);

  int64_t dim() const { return int64_t(scale_.size()); }
  bool empty() const { return scale_.empty(); }
  const std::vector<float>& scale() const { return scale_; }
  const std::vector<float>& offset() const { return offset_; }
  const std::vector<float>& input_min() const { return min_; }
  const std::vector<float>& input_max() const { return max_; }

  /// x (..., dim) -> normalised (new tensor; not recorded on the tape).
  Tensor normalize(const Tensor& x) const;
  Tensor unnormalize(const Tensor& y) const;
  void normalize_inplace(float* x, int64_t rows) const;

  void save(io::SafetensorsFile& file, const std::string& prefix) const;
  /// Throws if "<prefix>.scale" / ".offset" are absent or of different sizes.
  static LinearNormalizer load(const io::SafetensorsFile& file, const std::string& prefix);

 private:
  std::vector<float> scale_, offset_, min_, max_;
};

}  // namespace ipress::diffusion
