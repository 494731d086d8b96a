#pragma once
// Caching allocator behind tensor storage. Blocks are 64-byte aligned and rounded up to a size
// class (4 classes per power of two, so at most 25 % slack); freed blocks go to a per-class free
// list and are handed out again instead of being returned to the OS. On this VM, mapping and
// zeroing fresh pages dominates training with large activations, so reuse matters more than any
// kernel trick. Thread safe (one mutex; allocation is per tensor, not per element).
#include <cstddef>
#include <cstdint>

namespace ipress {

struct AllocatorStats {
  int64_t bytes_in_use = 0;     // handed out and not yet freed (rounded sizes)
  int64_t bytes_cached = 0;     // held in free lists
  int64_t allocations = 0;      // total allocate() calls
  int64_t cache_hits = 0;       // of which served from a free list
};

/// A block of at least `bytes` bytes (64-byte aligned; bytes may be 0). Throws ipress::Error
/// if the system is out of memory.
void* cached_allocate(size_t bytes);
/// Return a block obtained from cached_allocate with the same `bytes` (nullptr is ignored).
void cached_free(void* ptr, size_t bytes);
/// Give every cached (free) block back to the system.
void release_cached_memory();
AllocatorStats allocator_stats();
/// The size class a request of `bytes` is rounded up to.
size_t allocator_round_size(size_t bytes);

}  // namespace ipress
