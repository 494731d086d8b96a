// Reductions: sum / mean over everything or over dims, max over one dim.
#include <algorithm>
#include <limits>

#include "ipress/core/ops.h"
#include "ops_util.h"

namespace ipress {

using detail::check_input;
using detail::normalize_dim;

Tensor sum(const Tensor& x) {
  check_input("sum", x);
  const float* p = x.data();
  double acc = 0;
  for (int64_t i = 0; i < x.numel(); ++i) acc += p[i];
  Tensor out = scalar_tensor(static_cast<float>(acc));
  if (needs_grad({&x})) {
    const Shape s = x.shape();
    record_op("sum", out, {x}, [s](const Tensor& g) {
      return std::vector<Tensor>{full(s, g.item())};
    });
  }
  return out;
}

Tensor mean(const Tensor& x) {
  check_input("mean", x);
  return div(sum(x), static_cast<float>(x.numel()));
}

namespace {

// The keepdim shape of reducing `dims` of s, and the number of elements reduced.
Shape reduced_shape(const char* op, const Shape& s, const std::vector<int64_t>& dims,
                    int64_t& count) {
  if (dims.empty()) throw Error(std::string(op) + ": empty dim list for shape " + s.str());
  Shape keep = s;
  count = 1;
  std::vector<bool> seen(s.size(), false);
  for (int64_t d : dims) {
    const int64_t n = normalize_dim(op, d, s);
    if (seen[n]) throw Error(std::string(op) + ": dim " + std::to_string(d) + " repeated");
    seen[n] = true;
    keep[n] = 1;
    count *= s[n];
  }
  return keep;
}

Shape drop_ones(const Shape& s, const Shape& keep, const std::vector<int64_t>& dims) {
  Shape out;
  std::vector<bool> reduced(s.size(), false);
  for (int64_t d : dims) reduced[d < 0 ? d + s.size() : d] = true;
  for (int64_t i = 0; i < s.size(); ++i)
    if (!reduced[i]) out.push_back(keep[i]);
  return out;
}

}  // namespace

Tensor sum(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim) {
  check_input("sum", x);
  int64_t count;
  const Shape keep = reduced_shape("sum", x.shape(), dims, count);
  Tensor out;
  {
    NoGradGuard no_grad;
    out = detail::sum_to(x.detach(), keep);
    if (out.shares_storage(x)) out = out.clone();  // nothing reduced (all extents 1)
    if (!keepdim) out = reshape(out, drop_ones(x.shape(), keep, dims));
  }
  if (needs_grad({&x})) {
    const Shape s = x.shape();
    record_op("sum", out, {x}, [s, keep](const Tensor& g) {
      return std::vector<Tensor>{detail::broadcast_copy(reshape(g, keep), s)};
    });
  }
  return out;
}

Tensor mean(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim) {
  check_input("mean", x);
  int64_t count;
  reduced_shape("mean", x.shape(), dims, count);
  return div(sum(x, dims, keepdim), static_cast<float>(count));
}

Tensor max(const Tensor& x, int64_t dim, bool keepdim) {
  check_input("max", x);
  const Shape& s = x.shape();
  const int64_t d = normalize_dim("max", dim, s);
  int64_t outer = 1, inner = 1;
  for (int64_t i = 0; i < d; ++i) outer *= s[i];
  for (int64_t i = d + 1; i < s.size(); ++i) inner *= s[i];
  const int64_t n = s[d];
  Shape keep = s;
  keep[d] = 1;
  Tensor out = empty(keep);
  const bool grad = needs_grad({&x});
  // the argmax only for the backward (every element written below)
  const std::shared_ptr<int64_t[]> arg = grad ? detail::cached_indices(outer * inner) : nullptr;
  const float* px = x.data();
  float* po = out.data();
  for (int64_t o = 0; o < outer; ++o) {
    for (int64_t i = 0; i < inner; ++i) {
      const float* p = px + o * n * inner + i;
      int64_t best = 0;
      float v = p[0];
      for (int64_t k = 1; k < n; ++k) {
        const float c = p[k * inner];
        if (c > v || (c != c && v == v)) {  // NaN wins, as PyTorch
          v = c;
          best = k;
        }
      }
      po[o * inner + i] = v;
      if (arg) arg[o * inner + i] = best;
    }
  }
  if (!keepdim) {
    NoGradGuard no_grad;
    out = reshape(out, drop_ones(s, keep, {d}));
  }
  if (grad) {
    record_op("max", out, {x}, [s, arg, outer, inner, n](const Tensor& g) {
      Tensor dx = zeros(s);
      const float* pg = g.data();
      float* pd = dx.data();
      for (int64_t o = 0; o < outer; ++o)
        for (int64_t i = 0; i < inner; ++i)
          pd[(o * n + arg[o * inner + i]) * inner + i] = pg[o * inner + i];
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

}  // namespace ipress
