// Caching allocator: size classes, alignment, reuse of freed blocks (activation-sized blocks across
// steps), the cache limit and trims, thread safety.
#include <gtest/gtest.h>

#include <cstdint>
#include <thread>
#include <vector>

#include "ipress/base/error.h"
#include "ipress/core/allocator.h"
#include "ipress/core/ops.h"
#include "ipress/core/tensor.h"

using namespace ipress;

TEST(Allocator, SizeClassesBoundSlack) {
  EXPECT_EQ(allocator_round_size(1), 64u);
  EXPECT_EQ(allocator_round_size(64), 64u);
  EXPECT_EQ(allocator_round_size(65), 128u);
  for (size_t b : {300u, 1000u, 4097u, 1000000u, 123456789u}) {
    const size_t r = allocator_round_size(b);
    EXPECT_GE(r, b);
    EXPECT_LE(double(r), 1.25 * double(b) + 64) << b;  // at most 25 % slack above 256 B
    EXPECT_EQ(r % 64, 0u);
    EXPECT_EQ(allocator_round_size(r), r);  // classes are fixed points
  }
}

TEST(Allocator, FreedBlocksAreReused) {
  const size_t bytes = 3 << 20;
  void* p = cached_allocate(bytes);
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(reinterpret_cast<uintptr_t>(p) % 64, 0u);
  cached_free(p, bytes);
  const AllocatorStats before = allocator_stats();
  void* q = cached_allocate(bytes - 100);  // same size class
  const AllocatorStats after = allocator_stats();
  EXPECT_EQ(q, p);
  EXPECT_EQ(after.cache_hits, before.cache_hits + 1);
  cached_free(q, bytes - 100);
}

TEST(Allocator, TensorLoopReusesMemory) {
  { Tensor warm = empty({1000, 1000}); }
  const AllocatorStats before = allocator_stats();
  for (int i = 0; i < 10; ++i) {
    Tensor t = empty({1000, 1000});
    t.data()[0] = 1.f;
  }
  const AllocatorStats after = allocator_stats();
  EXPECT_EQ(after.allocations - before.allocations, 10);
  EXPECT_EQ(after.cache_hits - before.cache_hits, 10);
}

// A training-like loop of activation-sized buffers (40 MiB, above glibc's mmap threshold, the
// size whose fresh pages the kernel must zero): after the first pass, no block comes from the
// system any more.
TEST(Allocator, LargeBlocksAreCachedAcrossSteps) {
  auto step = [] {
    std::vector<Tensor> acts;
    for (int64_t mib : {40, 48, 40, 64}) acts.push_back(empty({mib << 18}));  // mib MiB of floats
    for (auto& a : acts) a.data()[a.numel() - 1] = 1.f;
  };
  step();
  const AllocatorStats before = allocator_stats();
  for (int i = 0; i < 3; ++i) step();
  const AllocatorStats after = allocator_stats();
  EXPECT_EQ(after.system_allocations, before.system_allocations);
  EXPECT_EQ(after.cache_hits - before.cache_hits, 12);
}

// max_pool2d keeps its argmax for the backward: 64-bit indices, twice its output's bytes. They come
// from this allocator too, so a training step takes them from the free lists like its activations
// (from the system, a 64 MB argmax was unmapped at every free and its pages mapped and cleared again
// at the next step). A (4, 64, 54, 72) input pools to (4, 64, 27, 36): 8 MB of indices.
TEST(Allocator, MaxPoolIndicesAreCachedAcrossSteps) {
  Tensor x = full({4, 64, 54, 72}, 0.5f);
  x.set_requires_grad(true);
  auto step = [&] {  // a training step: its gradient starts afresh
    x.zero_grad();
    const int64_t in_use = allocator_stats().bytes_in_use;
    Tensor y = max_pool2d(x, 3, 2, 1);
    const int64_t out_bytes = int64_t(allocator_round_size(size_t(y.numel()) * sizeof(float)));
    const int64_t idx_bytes = int64_t(allocator_round_size(size_t(y.numel()) * sizeof(int64_t)));
    EXPECT_EQ(allocator_stats().bytes_in_use - in_use, out_bytes + idx_bytes);
    sum(y).backward();
  };
  step();
  const AllocatorStats before = allocator_stats();
  for (int i = 0; i < 3; ++i) step();
  EXPECT_EQ(allocator_stats().system_allocations, before.system_allocations);
  x.zero_grad();
}

TEST(Allocator, CacheLimitBoundsFreeLists) {
  release_cached_memory();
  const size_t bytes = 1 << 20;  // a size class of its own
  const int64_t size = int64_t(allocator_round_size(bytes));
  set_allocator_cache_limit(size);
  void* a = cached_allocate(bytes);
  void* b = cached_allocate(bytes);
  const AllocatorStats s0 = allocator_stats();
  EXPECT_EQ(s0.cache_limit, size);
  cached_free(a, bytes);  // fits under the limit: cached
  cached_free(b, bytes);  // would exceed it: back to the system
  const AllocatorStats s1 = allocator_stats();
  EXPECT_EQ(s1.bytes_cached, size);
  EXPECT_EQ(s1.system_frees - s0.system_frees, 1);
  set_allocator_cache_limit(0);  // lowering the limit trims at once
  const AllocatorStats s2 = allocator_stats();
  EXPECT_EQ(s2.bytes_cached, 0);
  EXPECT_EQ(s2.system_frees - s1.system_frees, 1);
  // Trims take the largest blocks first.
  set_allocator_cache_limit(-1);
  void* small = cached_allocate(4096);
  void* big = cached_allocate(8 << 20);
  cached_free(small, 4096);
  cached_free(big, 8 << 20);
  set_allocator_cache_limit(int64_t(allocator_round_size(4096)));
  EXPECT_EQ(allocator_stats().bytes_cached, int64_t(allocator_round_size(4096)));
  EXPECT_EQ(cached_allocate(4096), small);  // still cached
  cached_free(small, 4096);
  EXPECT_THROW(set_allocator_cache_limit(-2), Error);
  set_allocator_cache_limit(-1);
  EXPECT_EQ(allocator_stats().cache_limit, -1);
}

TEST(Allocator, ConcurrentUseIsSafe) {
  auto work = [] {
    for (int i = 0; i < 2000; ++i) {
      const size_t b = 64 * (1 + (i * 7919) % 300);
      void* p = cached_allocate(b);
      static_cast<char*>(p)[0] = 1;
      cached_free(p, b);
    }
  };
  std::vector<std::thread> ts;
  for (int t = 0; t < 4; ++t) ts.emplace_back(work);
  for (auto& t : ts) t.join();
  release_cached_memory();
  EXPECT_EQ(allocator_stats().bytes_cached, 0);
}

#if defined(__SANITIZE_ADDRESS__)
// With IPRESS_SANITIZE, cached blocks are poisoned: a read after free or past the requested
// size is reported although the memory stays in the cache.
TEST(AllocatorDeathTest, PoisonedUnderAddressSanitizer) {
  EXPECT_DEATH(
      {
        float* p = static_cast<float*>(cached_allocate(100 * sizeof(float)));
        cached_free(p, 100 * sizeof(float));
        volatile float v = p[3];
        (void)v;
      },
      "use-after-poison");
  EXPECT_DEATH(
      {
        float* p = static_cast<float*>(cached_allocate(100 * sizeof(float)));
        volatile float v = p[101];  // inside the 448-byte class, past the 400 requested
        (void)v;
      },
      "use-after-poison");
}
#endif
