// Shape ops: views (reshape family) and materialising copies (permute, broadcast, concat, slice).
#include <algorithm>
#include <cstring>

#include "ipress/core/ops.h"
#include "ops_util.h"
#include "tensor_impl.h"

namespace ipress {

using detail::check_input;
using detail::normalize_dim;

Tensor reshape(const Tensor& x, const Shape& shape) {
  check_input("reshape", x);
  Shape target = shape;
  int64_t known = 1, infer = -1;
  for (int64_t i = 0; i < target.size(); ++i) {
    if (target[i] == -1) {
      if (infer >= 0) throw Error("reshape: more than one -1 in " + shape.str());
      infer = i;
    } else if (target[i] < 0) {
      throw Error("reshape: negative extent in " + shape.str());
    } else {
      known *= target[i];
    }
  }
  if (infer >= 0 && known > 0 && x.numel() % known == 0) target[infer] = x.numel() / known;
  if (target.numel() != x.numel() || (infer >= 0 && target[infer] < 0)) {
    throw Error("reshape: cannot view shape " + x.shape().str() + " (" +
                std::to_string(x.numel()) + " elements) as " + shape.str());
  }
  Tensor out = detail::make_view(x, target);
  if (needs_grad({&x})) {
    const Shape in_shape = x.shape();
    record_op("reshape", out, {x}, [in_shape](const Tensor& g) {
      return std::vector<Tensor>{reshape(g, in_shape)};
    });
  }
  return out;
}

Tensor flatten(const Tensor& x, int64_t start_dim, int64_t end_dim) {
  check_input("flatten", x);
  const Shape& s = x.shape();
  if (s.size() == 0) return reshape(x, Shape{1});
  const int64_t a = normalize_dim("flatten", start_dim, s), b = normalize_dim("flatten", end_dim, s);
  if (a > b) throw Error("flatten: start_dim after end_dim for shape " + s.str());
  Shape out;
  for (int64_t i = 0; i < a; ++i) out.push_back(s[i]);
  int64_t m = 1;
  for (int64_t i = a; i <= b; ++i) m *= s[i];
  out.push_back(m);
  for (int64_t i = b + 1; i < s.size(); ++i) out.push_back(s[i]);
  return reshape(x, out);
}

Tensor unsqueeze(const Tensor& x, int64_t dim) {
  check_input("unsqueeze", x);
  const Shape& s = x.shape();
  const int64_t n = s.size() + 1;
  const int64_t d = dim < 0 ? dim + n : dim;
  if (d < 0 || d >= n) {
    throw Error("unsqueeze: dim " + std::to_string(dim) + " out of range for shape " + s.str());
  }
  Shape out;
  for (int64_t i = 0; i < n; ++i) out.push_back(i < d ? s[i] : (i == d ? 1 : s[i - 1]));
  return reshape(x, out);
}

Tensor squeeze(const Tensor& x, int64_t dim) {
  check_input("squeeze", x);
  const Shape& s = x.shape();
  const int64_t d = normalize_dim("squeeze", dim, s);
  if (s[d] != 1) {
    throw Error("squeeze: dim " + std::to_string(dim) + " of shape " + s.str() +
                " has extent " + std::to_string(s[d]) + ", not 1");
  }
  Shape out;
  for (int64_t i = 0; i < s.size(); ++i)
    if (i != d) out.push_back(s[i]);
  return reshape(x, out);
}

Tensor permute(const Tensor& x, const std::vector<int64_t>& dims) {
  check_input("permute", x);
  const Shape& s = x.shape();
  const int64_t nd = s.size();
  if (static_cast<int64_t>(dims.size()) != nd) {
    throw Error("permute: " + std::to_string(dims.size()) + " dims given for shape " + s.str());
  }
  std::vector<int64_t> perm(nd);
  std::vector<bool> seen(nd, false);
  for (int64_t i = 0; i < nd; ++i) {
    perm[i] = normalize_dim("permute", dims[i], s);
    if (seen[perm[i]]) throw Error("permute: repeated dim in permutation of shape " + s.str());
    seen[perm[i]] = true;
  }
  int64_t in_strides[kMaxDims];
  {
    int64_t st = 1;
    for (int64_t i = nd - 1; i >= 0; --i) {
      in_strides[i] = st;
      st *= s[i];
    }
  }
  Shape os;
  int64_t src_strides[kMaxDims];  // stride in x of each output dim
  for (int64_t i = 0; i < nd; ++i) {
    os.push_back(s[perm[i]]);
    src_strides[i] = in_strides[perm[i]];
  }
  Tensor out = empty(os);
  const float* px = x.data();
  float* po = out.data();
  const int64_t len = os[nd - 1], inner = src_strides[nd - 1];
  const int64_t rows = out.numel() / len;
  detail::parallel_for(rows, std::max<int64_t>(1, detail::kElementwiseGrain / len),
                       [&](int64_t r0, int64_t r1) {
                         for (int64_t row = r0; row < r1; ++row) {
                           int64_t rem = row, off = 0;
                           for (int64_t d = nd - 2; d >= 0; --d) {
                             off += (rem % os[d]) * src_strides[d];
                             rem /= os[d];
                           }
                           const float* p = px + off;
                           float* q = po + row * len;
                           for (int64_t i = 0; i < len; ++i) q[i] = p[i * inner];
                         }
                       });
  if (needs_grad({&x})) {
    std::vector<int64_t> inverse(nd);
    for (int64_t i = 0; i < nd; ++i) inverse[perm[i]] = i;
    record_op("permute", out, {x}, [inverse](const Tensor& g) {
      return std::vector<Tensor>{permute(g, inverse)};
    });
  }
  return out;
}

Tensor transpose(const Tensor& x, int64_t dim0, int64_t dim1) {
  check_input("transpose", x);
  const int64_t a = normalize_dim("transpose", dim0, x.shape());
  const int64_t b = normalize_dim("transpose", dim1, x.shape());
  std::vector<int64_t> perm(x.ndim());
  for (int64_t i = 0; i < x.ndim(); ++i) perm[i] = i;
  std::swap(perm[a], perm[b]);
  return permute(x, perm);
}

Tensor broadcast_to(const Tensor& x, const Shape& shape) {
  check_input("broadcast_to", x);
  const Shape joined = detail::broadcast_shapes("broadcast_to", x.shape(), shape);
  if (joined != shape) {
    throw Error("broadcast_to: shape " + x.shape().str() + " cannot be broadcast to " +
                shape.str());
  }
  Tensor out = detail::broadcast_copy(x, shape);
  if (needs_grad({&x})) {
    const Shape in_shape = x.shape();
    record_op("broadcast_to", out, {x}, [in_shape](const Tensor& g) {
      return std::vector<Tensor>{detail::sum_to(g, in_shape)};
    });
  }
  return out;
}

namespace {

// x viewed as (outer, extent, inner) around dim d.
void split_at(const Shape& s, int64_t d, int64_t& outer, int64_t& inner) {
  outer = 1;
  inner = 1;
  for (int64_t i = 0; i < d; ++i) outer *= s[i];
  for (int64_t i = d + 1; i < s.size(); ++i) inner *= s[i];
}

}  // namespace

Tensor concat(const std::vector<Tensor>& xs, int64_t dim) {
  if (xs.empty()) throw Error("concat: no tensors given");
  for (size_t i = 0; i < xs.size(); ++i) check_input("concat", xs[i], "an input");
  const Shape& s0 = xs[0].shape();
  const int64_t d = normalize_dim("concat", dim, s0);
  int64_t total = 0;
  for (const Tensor& t : xs) {
    const Shape& s = t.shape();
    bool ok = s.size() == s0.size();
    for (int64_t i = 0; ok && i < s.size(); ++i) ok = (i == d) || s[i] == s0[i];
    if (!ok) {
      throw Error("concat: shapes " + s0.str() + " and " + s.str() + " differ outside dim " +
                  std::to_string(dim));
    }
    total += s[d];
  }
  Shape os = s0;
  os[d] = total;
  Tensor out = empty(os);
  int64_t outer, inner;
  split_at(os, d, outer, inner);
  float* po = out.data();
  int64_t offset = 0;  // along dim d
  std::vector<int64_t> extents;
  for (const Tensor& t : xs) {
    const int64_t e = t.shape()[d];
    const float* pt = t.data();
    for (int64_t o = 0; o < outer; ++o) {
      std::memcpy(po + (o * total + offset) * inner, pt + o * e * inner,
                  sizeof(float) * e * inner);
    }
    offset += e;
    extents.push_back(e);
  }
  if (needs_grad(xs)) {
    std::vector<bool> need;
    for (const Tensor& t : xs) need.push_back(t.requires_grad());
    record_op("concat", out, xs, [d, extents, need](const Tensor& g) {
      std::vector<Tensor> grads;
      int64_t start = 0;
      for (size_t i = 0; i < extents.size(); ++i) {
        grads.push_back(need[i] ? narrow(g, d, start, extents[i]) : Tensor());
        start += extents[i];
      }
      return grads;
    });
  }
  return out;
}

Tensor stack(const std::vector<Tensor>& xs, int64_t dim) {
  if (xs.empty()) throw Error("stack: no tensors given");
  std::vector<Tensor> parts;
  for (const Tensor& t : xs) {
    check_input("stack", t, "an input");
    if (t.shape() != xs[0].shape()) {
      throw Error("stack: shapes " + xs[0].shape().str() + " and " + t.shape().str() + " differ");
    }
    parts.push_back(unsqueeze(t, dim));
  }
  return concat(parts, dim);
}

Tensor slice(const Tensor& x, int64_t dim, int64_t start, int64_t end) {
  check_input("slice", x);
  const Shape& s = x.shape();
  const int64_t d = normalize_dim("slice", dim, s);
  const int64_t n = s[d];
  int64_t a = start < 0 ? start + n : start;
  int64_t b = end < 0 ? end + n : end;
  a = std::clamp<int64_t>(a, 0, n);
  b = std::clamp<int64_t>(b, 0, n);
  if (b <= a) {
    throw Error("slice: range [" + std::to_string(start) + ", " + std::to_string(end) +
                ") of dim " + std::to_string(dim) + " in shape " + s.str() + " is empty");
  }
  Shape os = s;
  os[d] = b - a;
  int64_t outer, inner;
  split_at(s, d, outer, inner);
  Tensor out = empty(os);
  const float* px = x.data();
  float* po = out.data();
  const int64_t len = (b - a) * inner;
  for (int64_t o = 0; o < outer; ++o) {
    std::memcpy(po + o * len, px + (o * n + a) * inner, sizeof(float) * len);
  }
  if (needs_grad({&x})) {
    record_op("slice", out, {x}, [s, d, a, b, outer, inner, n](const Tensor& g) {
      Tensor dx = zeros(s);
      const int64_t len = (b - a) * inner;
      const float* pg = g.data();
      float* pd = dx.data();
      for (int64_t o = 0; o < outer; ++o) {
        std::memcpy(pd + (o * n + a) * inner, pg + o * len, sizeof(float) * len);
      }
      return std::vector<Tensor>{dx};
    });
  }
  return out;
}

Tensor narrow(const Tensor& x, int64_t dim, int64_t start, int64_t length) {
  check_input("narrow", x);
  const int64_t d = normalize_dim("narrow", dim, x.shape());
  const int64_t n = x.shape()[d];
  const int64_t a = start < 0 ? start + n : start;
  if (a < 0 || length <= 0 || a + length > n) {
    throw Error("narrow: start " + std::to_string(start) + " length " + std::to_string(length) +
                " outside dim " + std::to_string(dim) + " of shape " + x.shape().str());
  }
  return slice(x, d, a, a + length);
}

}  // namespace ipress
