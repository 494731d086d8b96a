#include "ipress/vision/crop.h"

#include <cmath>
#include <cstring>
#include <string>

#include "ipress/base/error.h"

namespace ipress::vision {
namespace {

void check_crop(const Tensor& images, int64_t ch, int64_t cw, const char* who) {
  if (!images.defined() || images.ndim() != 4)
    throw Error(std::string(who) + ": expected images (N,C,H,W), got " + shape_str(images));
  if (ch <= 0 || cw <= 0 || ch > images.dim(2) || cw > images.dim(3))
    throw Error(std::string(who) + ": crop " + std::to_string(ch) + "x" + std::to_string(cw) +
                " does not fit images " + shape_str(images));
}

}  // namespace

Tensor frames_to_tensor(const uint8_t* frames, int64_t n, int64_t h, int64_t w) {
  if (n <= 0 || h <= 0 || w <= 0) throw Error("frames_to_tensor: sizes must be positive");
  Tensor out = empty({n, 3, h, w});
  float* o = out.data();
  for (int64_t i = 0; i < n; ++i)
    for (int64_t y = 0; y < h; ++y)
      for (int64_t x = 0; x < w; ++x)
        for (int64_t c = 0; c < 3; ++c)
          o[((i * 3 + c) * h + y) * w + x] = float(frames[((i * h + y) * w + x) * 3 + c]) / 255.f;
  return out;
}

Tensor to_signed_unit(const Tensor& images) {
  Tensor out = empty(images.shape());
  const float* a = images.data();
  float* o = out.data();
  const int64_t n = images.numel();  // (a call per element in the condition kept the loop scalar)
  for (int64_t i = 0; i < n; ++i) o[i] = 2.f * a[i] - 1.f;
  return out;
}

Tensor crop_at(const Tensor& images, const std::vector<int64_t>& top, const std::vector<int64_t>& left, int64_t ch,
               int64_t cw) {
  check_crop(images, ch, cw, "crop_at");
  const int64_t n = images.dim(0), c = images.dim(1), h = images.dim(2), w = images.dim(3);
  if (int64_t(top.size()) != n || int64_t(left.size()) != n)
    throw Error("crop_at: need one offset per image (" + std::to_string(n) + ")");
  Tensor out = empty({n, c, ch, cw});
  const float* a = images.data();
  float* o = out.data();
  for (int64_t i = 0; i < n; ++i) {
    if (top[i] < 0 || left[i] < 0 || top[i] + ch > h || left[i] + cw > w)
      throw Error("crop_at: offset (" + std::to_string(top[i]) + "," + std::to_string(left[i]) + ") of a " +
                  std::to_string(ch) + "x" + std::to_string(cw) + " crop leaves images " + shape_str(images));
    for (int64_t k = 0; k < c; ++k)
      for (int64_t y = 0; y < ch; ++y)
        std::memcpy(o + ((i * c + k) * ch + y) * cw, a + ((i * c + k) * h + top[i] + y) * w + left[i],
                    sizeof(float) * size_t(cw));
  }
  return out;
}

Tensor random_crop(const Tensor& images, int64_t ch, int64_t cw, Generator& gen, const RowSlice& slice) {
  check_crop(images, ch, cw, "random_crop");
  const int64_t n = images.dim(0), h = images.dim(2), w = images.dim(3), total = slice.rows(n);
  std::vector<int64_t> top(total), left(total);
  for (int64_t i = 0; i < total; ++i) {
    top[i] = int64_t(std::floor(gen.uniform() * double(h - ch)));
    left[i] = int64_t(std::floor(gen.uniform() * double(w - cw)));
  }
  if (total == n) return crop_at(images, top, left, ch, cw);
  return crop_at(images, std::vector<int64_t>(top.begin() + slice.first, top.begin() + slice.first + n),
                 std::vector<int64_t>(left.begin() + slice.first, left.begin() + slice.first + n), ch, cw);
}

Tensor center_crop(const Tensor& images, int64_t ch, int64_t cw) {
  check_crop(images, ch, cw, "center_crop");
  const int64_t n = images.dim(0);
  const int64_t top = int64_t(std::nearbyint(double(images.dim(2) - ch) / 2.0));  // half-to-even
  const int64_t left = int64_t(std::nearbyint(double(images.dim(3) - cw) / 2.0));
  return crop_at(images, std::vector<int64_t>(n, top), std::vector<int64_t>(n, left), ch, cw);
}

}  // namespace ipress::vision
