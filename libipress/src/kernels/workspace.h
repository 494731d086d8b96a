#pragma once
// Per-thread scratch buffers for the kernels (private to libipress/src/kernels). Each OpenMP
// worker (and the calling thread) keeps its buffers between calls, so steady-state training
// never maps fresh pages for im2col scratch. Buffers only grow; contents are unspecified.
// Every buffer starts on a 64-byte cache line: the products read them with 64-byte vector loads
// (im2col columns as op(B) rows read in place, the few-column kernel's transposed B), and a
// std::vector's own start (16 bytes past a line for the large ones) split every such load in two
// lines, which held the batch-1 U-Net's weight stream to 13 GB/s instead of 19 (bench/RESULTS.md,
// session 24).
#include <cstddef>
#include <cstdint>
#include <vector>

namespace ipress::kernels::detail {

enum class Slot { kCol = 0, kTemp = 1, kGrad = 2, kPartial = 3, kWeight = 4, kTransform = 5, kCount = 6 };

/// n elements of b from its first 64-byte line on (b grows to hold them past that line's start).
template <class T>
T* line_aligned(std::vector<T>& b, std::size_t n) {
  static_assert(sizeof(T) <= 64 && 64 % sizeof(T) == 0, "elements tile a cache line");
  const std::size_t slack = 64 / sizeof(T);
  if (b.size() < n + slack) b.resize(n + slack);
  const auto p = reinterpret_cast<std::uintptr_t>(b.data());
  return reinterpret_cast<T*>((p + 63) & ~static_cast<std::uintptr_t>(63));
}

inline float* workspace(Slot slot, std::size_t n) {
  thread_local std::vector<float> buffers[static_cast<int>(Slot::kCount)];
  return line_aligned(buffers[static_cast<int>(slot)], n);
}

}  // namespace ipress::kernels::detail
