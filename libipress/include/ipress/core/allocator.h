#pragma once
// Caching allocator behind tensor storage. Blocks are 64-byte aligned and rounded up to a size
// class (4 classes per power of two, so at most 25 % slack); freed blocks go to a per-class free
// list and are handed out again instead of being returned to the OS. On this VM, mapping and
// zeroing fresh pages dominates training with large activations, so reuse matters more than any
// kernel trick. Thread safe (one mutex; allocation is per tensor, not per element).
// The free lists are bounded by a cache limit (default: unlimited, i.e. a steady-state training
// loop never maps a fresh page after its first step): a freed block that would push the cached
// bytes past the limit goes back to the system instead. release_cached_memory() trims to zero.
#include <cstddef>
#include <cstdint>

#include "ipress/base/error.h"

namespace ipress {

struct AllocatorStats {
  int64_t bytes_in_use = 0;     // handed out and not yet freed (rounded sizes)
  int64_t bytes_cached = 0;     // held in free lists
  int64_t allocations = 0;      // total allocate() calls
  int64_t cache_hits = 0;       // of which served from a free list
  int64_t system_allocations = 0;  // blocks obtained from the system (aligned_alloc)
  int64_t system_frees = 0;        // blocks given back (over the limit, trims)
  int64_t cache_limit = -1;        // bytes; -1 = unlimited
};

/// A block of at least `bytes` bytes (64-byte aligned; bytes may be 0). Throws ipress::Error
/// if the system is out of memory.
void* cached_allocate(size_t bytes);
/// Return a block obtained from cached_allocate with the same `bytes` (nullptr is ignored).
void cached_free(void* ptr, size_t bytes);
/// Give every cached (free) block back to the system.
void release_cached_memory();
/// Bound the bytes held in free lists (-1 = unlimited, the default); cached blocks beyond a new,
/// lower limit are given back at once (largest first). Throws ipress::Error for limits < -1.
void set_allocator_cache_limit(int64_t bytes);
AllocatorStats allocator_stats();

/// Thrown by cached_allocate when an AllocationBudget of the calling thread would be exceeded.
class AllocationBudgetExceeded : public Error {
 public:
  using Error::Error;
};

/// While alive, tensor allocations made on the constructing thread may take at most `bytes` in
/// total (rounded sizes; frees do not give budget back); the one that would pass it throws
/// AllocationBudgetExceeded. For building a model whose size a file dictates: a checkpoint whose
/// configuration asks for far more parameters than the file holds is refused before the memory is
/// taken (io/checkpoint.h: model_budget_bytes). Budgets nest; the innermost applies.
class AllocationBudget {
 public:
  explicit AllocationBudget(int64_t bytes);
  ~AllocationBudget();
  AllocationBudget(const AllocationBudget&) = delete;
  AllocationBudget& operator=(const AllocationBudget&) = delete;

 private:
  int64_t outer_bytes_, outer_used_;
};
/// The size class a request of `bytes` is rounded up to.
size_t allocator_round_size(size_t bytes);

}  // namespace ipress
