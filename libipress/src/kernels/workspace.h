#pragma once
// Per-thread scratch buffers for the kernels (private to libipress/src/kernels). Each OpenMP
// worker (and the calling thread) keeps its buffers between calls, so steady-state training
// never maps fresh pages for im2col scratch. Buffers only grow; contents are unspecified.
#include <cstddef>
#include <vector>

namespace ipress::kernels::detail {

enum class Slot { kCol = 0, kTemp = 1, kGrad = 2, kPartial = 3, kWeight = 4, kCount = 5 };

inline float* workspace(Slot slot, std::size_t n) {
  thread_local std::vector<float> buffers[static_cast<int>(Slot::kCount)];
  std::vector<float>& b = buffers[static_cast<int>(slot)];
  if (b.size() < n) b.resize(n);
  return b.data();
}

}  // namespace ipress::kernels::detail
