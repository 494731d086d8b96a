#include "ipress/core/allocator.h"

#include <algorithm>
#include <cstdlib>
#include <iterator>
#include <map>
#include <mutex>
#include <vector>

#include "ipress/base/error.h"

// Under AddressSanitizer, cached blocks are poisoned while free and the slack past the requested
// size stays poisoned, so reuse does not hide use-after-free or overflow bugs.
#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/asan_interface.h>
#define IPRESS_POISON(p, n) ASAN_POISON_MEMORY_REGION(p, n)
#define IPRESS_UNPOISON(p, n) ASAN_UNPOISON_MEMORY_REGION(p, n)
#else
#define IPRESS_POISON(p, n) ((void)(p), (void)(n))
#define IPRESS_UNPOISON(p, n) ((void)(p), (void)(n))
#endif

namespace ipress {
namespace {

constexpr size_t kAlignment = 64;

struct Cache {
  std::mutex mutex;
  std::map<size_t, std::vector<void*>> free_lists;  // ordered: trims take the largest first
  AllocatorStats stats;
};

// Leaked on purpose: tensors with static storage duration may be freed after main returns.
Cache& cache() {
  static Cache* c = new Cache();
  return *c;
}

void give_back(Cache& c, void* p, size_t size) {
  IPRESS_UNPOISON(p, size);
  std::free(p);
  ++c.stats.system_frees;
}

// Frees cached blocks, largest first, until bytes_cached <= target.
void trim_locked(Cache& c, int64_t target) {
  while (c.stats.bytes_cached > target && !c.free_lists.empty()) {
    auto it = std::prev(c.free_lists.end());
    std::vector<void*>& v = it->second;
    while (!v.empty() && c.stats.bytes_cached > target) {
      give_back(c, v.back(), it->first);
      v.pop_back();
      c.stats.bytes_cached -= static_cast<int64_t>(it->first);
    }
    if (v.empty()) c.free_lists.erase(it);
  }
}

void release_locked(Cache& c) { trim_locked(c, 0); }

}  // namespace

size_t allocator_round_size(size_t bytes) {
  if (bytes <= 4 * kAlignment) return ((bytes + kAlignment - 1) / kAlignment) * kAlignment;
  // 4 classes per power of two: step = 2^floor(log2(bytes-1)) / 4.
  size_t top = 1;
  while ((top << 1) <= bytes - 1) top <<= 1;
  const size_t step = top / 4;
  return ((bytes + step - 1) / step) * step;
}

namespace {
// The innermost AllocationBudget of this thread: bytes it allows (-1: none) and bytes taken so far.
thread_local int64_t t_budget_bytes = -1;
thread_local int64_t t_budget_used = 0;
}  // namespace

AllocationBudget::AllocationBudget(int64_t bytes) : outer_bytes_(t_budget_bytes), outer_used_(t_budget_used) {
  t_budget_bytes = bytes < 0 ? 0 : bytes;
  t_budget_used = 0;
}

AllocationBudget::~AllocationBudget() {
  t_budget_bytes = outer_bytes_;
  t_budget_used = outer_used_;
}

void* cached_allocate(size_t bytes) {
  const size_t size = allocator_round_size(bytes == 0 ? 1 : bytes);
  if (t_budget_bytes >= 0) {
    if (static_cast<int64_t>(size) > t_budget_bytes - t_budget_used)
      throw AllocationBudgetExceeded("allocation of " + std::to_string(size) + " bytes exceeds the budget of " +
                                     std::to_string(t_budget_bytes) + " bytes (" + std::to_string(t_budget_used) +
                                     " already taken)");
    t_budget_used += static_cast<int64_t>(size);
  }
  Cache& c = cache();
  {
    std::lock_guard<std::mutex> lock(c.mutex);
    ++c.stats.allocations;
    auto it = c.free_lists.find(size);
    if (it != c.free_lists.end() && !it->second.empty()) {
      void* p = it->second.back();
      it->second.pop_back();
      ++c.stats.cache_hits;
      c.stats.bytes_cached -= static_cast<int64_t>(size);
      c.stats.bytes_in_use += static_cast<int64_t>(size);
      IPRESS_UNPOISON(p, bytes);
      return p;
    }
  }
  void* p = std::aligned_alloc(kAlignment, size);
  if (p == nullptr) {
    // Cached blocks of other sizes may be what stands between us and success.
    {
      std::lock_guard<std::mutex> lock(c.mutex);
      release_locked(c);
    }
    p = std::aligned_alloc(kAlignment, size);
    if (p == nullptr) {
      throw Error("allocator: out of memory allocating " + std::to_string(size) + " bytes");
    }
  }
  std::lock_guard<std::mutex> lock(c.mutex);
  c.stats.bytes_in_use += static_cast<int64_t>(size);
  ++c.stats.system_allocations;
  IPRESS_POISON(static_cast<char*>(p) + bytes, size - bytes);
  return p;
}

void cached_free(void* ptr, size_t bytes) {
  if (ptr == nullptr) return;
  const size_t size = allocator_round_size(bytes == 0 ? 1 : bytes);
  Cache& c = cache();
  std::lock_guard<std::mutex> lock(c.mutex);
  c.stats.bytes_in_use -= static_cast<int64_t>(size);
  if (c.stats.cache_limit >= 0 && c.stats.bytes_cached + static_cast<int64_t>(size) > c.stats.cache_limit) {
    give_back(c, ptr, size);
    return;
  }
  IPRESS_POISON(ptr, size);
  c.free_lists[size].push_back(ptr);
  c.stats.bytes_cached += static_cast<int64_t>(size);
}

void set_allocator_cache_limit(int64_t bytes) {
  if (bytes < -1) throw Error("allocator: cache limit must be >= 0 bytes or -1 (unlimited), got " + std::to_string(bytes));
  Cache& c = cache();
  std::lock_guard<std::mutex> lock(c.mutex);
  c.stats.cache_limit = bytes;
  if (bytes >= 0) trim_locked(c, bytes);
}

void release_cached_memory() {
  Cache& c = cache();
  std::lock_guard<std::mutex> lock(c.mutex);
  release_locked(c);
}

AllocatorStats allocator_stats() {
  Cache& c = cache();
  std::lock_guard<std::mutex> lock(c.mutex);
  return c.stats;
}

}  // namespace ipress
