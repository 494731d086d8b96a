#pragma once
// Private helpers shared by the op sources: argument checks with op-named messages,
// broadcasting geometry, reduce-to-shape, and a deterministic parallel-for over index ranges.
#include <memory>
#include <string>
#include <vector>

#include "ipress/base/error.h"
#include "ipress/base/threads.h"
#include "ipress/core/autograd.h"
#include "ipress/core/tensor.h"

namespace ipress {
namespace detail {

/// Throws "<op>: <what> is undefined" / "... is empty (shape ...)".
void check_input(const char* op, const Tensor& t, const char* what = "input");
/// Normalise a possibly negative dim against ndim; throws naming op and shape.
int64_t normalize_dim(const char* op, int64_t dim, const Shape& shape);
/// Numpy broadcast of two shapes; throws "<op>: shapes A and B are not broadcastable".
Shape broadcast_shapes(const char* op, const Shape& a, const Shape& b);
/// Element strides of `in` when read as `out` (broadcast dims get stride 0); in is right-aligned.
void broadcast_strides(const Shape& in, const Shape& out, int64_t* strides);
/// Sum g (shape out) down to `shape` which broadcasts to out. Returns g itself if equal.
Tensor sum_to(const Tensor& g, const Shape& shape);
/// Materialise x broadcast to `shape`.
Tensor broadcast_copy(const Tensor& x, const Shape& shape);
/// n uninitialised indices for a tape node (max_pool2d's and max's argmax), from the tensors'
/// caching allocator: a training step frees and takes them again like its activations, where
/// from the system a large one (max_pool2d's 64 MB for ResNet-18's stem on 128 frames, past
/// glibc's mmap threshold) was unmapped at every free and its pages faulted in at every step.
std::shared_ptr<int64_t[]> cached_indices(int64_t n);

/// Run f(begin, end) over [0, n) split into at most num_threads() contiguous chunks when
/// n >= grain (static partition: results do not depend on scheduling).
template <class F>
void parallel_for(int64_t n, int64_t grain, F&& f) {
  const int nt = num_threads();
  if (n < grain || nt <= 1) {
    if (n > 0) f(int64_t{0}, n);
    return;
  }
  int64_t chunks = std::min<int64_t>(nt, (n + grain - 1) / grain);
#pragma omp parallel for num_threads(nt) schedule(static)
  for (int64_t c = 0; c < chunks; ++c) f(c * n / chunks, (c + 1) * n / chunks);
}

constexpr int64_t kElementwiseGrain = 1 << 15;

}  // namespace detail
}  // namespace ipress
