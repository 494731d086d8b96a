#include "ops_util.h"

#include "ipress/core/allocator.h"

#include <algorithm>

namespace ipress {
namespace detail {

void check_input(const char* op, const Tensor& t, const char* what) {
  if (!t.defined()) throw Error(std::string(op) + ": " + what + " is undefined");
  if (t.numel() == 0) {
    throw Error(std::string(op) + ": " + what + " is empty (shape " + t.shape().str() + ")");
  }
}

int64_t normalize_dim(const char* op, int64_t dim, const Shape& shape) {
  const int64_t n = shape.size();
  const int64_t d = dim < 0 ? dim + n : dim;
  if (d < 0 || d >= n) {
    throw Error(std::string(op) + ": dim " + std::to_string(dim) + " out of range for shape " +
                shape.str());
  }
  return d;
}

Shape broadcast_shapes(const char* op, const Shape& a, const Shape& b) {
  const int64_t n = std::max(a.size(), b.size());
  std::vector<int64_t> out(n);
  for (int64_t i = 0; i < n; ++i) {
    const int64_t ia = i - (n - a.size()), ib = i - (n - b.size());
    const int64_t da = ia >= 0 ? a[ia] : 1, db = ib >= 0 ? b[ib] : 1;
    if (da != db && da != 1 && db != 1) {
      throw Error(std::string(op) + ": shapes " + a.str() + " and " + b.str() +
                  " are not broadcastable");
    }
    out[i] = da == 1 ? db : da;
  }
  return Shape(out);
}

void broadcast_strides(const Shape& in, const Shape& out, int64_t* strides) {
  const int64_t n = out.size(), off = out.size() - in.size();
  int64_t s = 1;
  for (int64_t i = n - 1; i >= 0; --i) {
    const int64_t ii = i - off;
    if (ii < 0 || in[ii] == 1) {
      strides[i] = 0;
    } else {
      strides[i] = s;
    }
    if (ii >= 0) s *= in[ii];
  }
}

namespace {

// Visit every element of `out` shape row by row (all dims but the last): f(row_offset_in,
// out_offset, len, inner_stride_in). Serial; callers parallelise if worthwhile.
template <class F>
void for_each_row(const Shape& out, const int64_t* in_strides, int64_t row_begin, int64_t row_end,
                  F&& f) {
  const int64_t nd = out.size();
  const int64_t len = nd ? out[nd - 1] : 1;
  const int64_t inner = nd ? in_strides[nd - 1] : 0;
  int64_t idx[kMaxDims] = {};
  // decompose row_begin into a multi-index over dims 0..nd-2
  int64_t r = row_begin;
  for (int64_t d = nd - 2; d >= 0; --d) {
    idx[d] = r % out[d];
    r /= out[d];
  }
  int64_t in_off = 0;
  for (int64_t d = 0; d + 1 < nd; ++d) in_off += idx[d] * in_strides[d];
  for (int64_t row = row_begin; row < row_end; ++row) {
    f(in_off, row * len, len, inner);
    for (int64_t d = nd - 2; d >= 0; --d) {
      in_off += in_strides[d];
      if (++idx[d] < out[d]) break;
      in_off -= idx[d] * in_strides[d];
      idx[d] = 0;
    }
  }
}

}  // namespace

std::shared_ptr<int64_t[]> cached_indices(int64_t n) {
  const size_t bytes = static_cast<size_t>(n) * sizeof(int64_t);
  return std::shared_ptr<int64_t[]>(static_cast<int64_t*>(cached_allocate(bytes)),
                                    [bytes](int64_t* p) { cached_free(p, bytes); });
}

Tensor broadcast_copy(const Tensor& x, const Shape& shape) {
  int64_t strides[kMaxDims];
  broadcast_strides(x.shape(), shape, strides);
  Tensor out = empty(shape);
  const float* src = x.data();
  float* dst = out.data();
  const int64_t rows = shape.size() ? shape.numel() / shape.back() : 1;
  const int64_t len = shape.size() ? shape.back() : 1;
  parallel_for(rows, std::max<int64_t>(1, kElementwiseGrain / std::max<int64_t>(len, 1)),
               [&](int64_t b, int64_t e) {
                 for_each_row(shape, strides, b, e,
                              [&](int64_t in_off, int64_t out_off, int64_t n, int64_t s) {
                                const float* p = src + in_off;
                                float* q = dst + out_off;
                                if (s == 0) {
                                  std::fill(q, q + n, *p);
                                } else {
                                  for (int64_t i = 0; i < n; ++i) q[i] = p[i];
                                }
                              });
               });
  return out;
}

Tensor sum_to(const Tensor& g, const Shape& shape) {
  if (g.shape() == shape) return g;
  const Shape& gs = g.shape();
  // Strides of the (smaller) target within g's index space; reduced dims get stride 0.
  int64_t strides[kMaxDims];
  broadcast_strides(shape, gs, strides);
  std::vector<double> acc(static_cast<size_t>(shape.numel()), 0.0);
  const float* src = g.data();
  const int64_t len = gs.size() ? gs.back() : 1, rows = gs.size() ? gs.numel() / len : 1;
  if (shape.numel() == len && len > 1 && strides[gs.size() - 1] == 1) {
    // the rows summed into one (a bias gradient): each thread its columns, over the rows in order
    // (the order of the general loop below, so the same sums whatever the thread count)
    parallel_for(len, std::max<int64_t>(16, kElementwiseGrain / rows), [&](int64_t b, int64_t e) {
      double* q = acc.data();
      for (int64_t r = 0; r < rows; ++r) {
        const float* p = src + r * len;
        for (int64_t j = b; j < e; ++j) q[j] += p[j];
      }
    });
  } else {
    for_each_row(gs, strides, 0, rows, [&](int64_t out_off, int64_t in_off, int64_t n, int64_t s) {
      // here "in" is g (contiguous rows) and "out" the target (strided)
      const float* p = src + in_off;
      double* q = acc.data() + out_off;
      if (s == 0) {
        double t = 0;
        for (int64_t i = 0; i < n; ++i) t += p[i];
        *q += t;
      } else {
        for (int64_t i = 0; i < n; ++i) q[i] += p[i];
      }
    });
  }
  Tensor out = empty(shape);
  float* o = out.data();
  for (size_t i = 0; i < acc.size(); ++i) o[i] = static_cast<float>(acc[i]);
  return out;
}

}  // namespace detail
}  // namespace ipress
