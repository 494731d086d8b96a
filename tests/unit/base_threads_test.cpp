// base/threads.h: the thread count, and ThreadCountScope, which library entry points use so that
// they leave the caller's count as they found it (a scope with n <= 0 keeps it).
#include "ipress/base/threads.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <vector>

#include "ipress/base/error.h"
#include "ipress/base/worker_pool.h"

using namespace ipress;

TEST(Threads, ScopeSetsAndRestoresTheCount) {
  const int before = num_threads();
  set_num_threads(3);
  {
    const ThreadCountScope scope(1);
    EXPECT_EQ(num_threads(), 1);
    {
      const ThreadCountScope keep(0);
      EXPECT_EQ(num_threads(), 1);
    }
    EXPECT_EQ(num_threads(), 1);
  }
  EXPECT_EQ(num_threads(), 3);
  try {
    const ThreadCountScope scope(2);
    throw Error("unwinding");
  } catch (const Error&) {
  }
  EXPECT_EQ(num_threads(), 3);
  set_num_threads(before);
}

TEST(WorkerPool, EveryItemOnceWorkersInRangeAndTheFirstErrorRethrown) {
  for (int threads : {1, 2, 5}) {
    std::vector<int64_t> items = {4, 8, 15, 16, 23, 42};
    std::vector<std::atomic<int>> seen(43);
    std::atomic<int> bad_worker{0};
    for_each_item(items, threads, [&](int64_t i, int w) {
      ++seen[static_cast<size_t>(i)];
      if (w < 0 || w >= threads) ++bad_worker;
    });
    for (int64_t i = 0; i < 43; ++i)
      EXPECT_EQ(seen[static_cast<size_t>(i)].load(), std::count(items.begin(), items.end(), i) ? 1 : 0) << i;
    EXPECT_EQ(bad_worker.load(), 0);
    std::atomic<int> ran{0};
    EXPECT_THROW(for_each_item(items, threads, [&](int64_t i, int) {
                   ++ran;
                   if (i == 4) throw Error("item 4 failed");
                 }),
                 Error);
    EXPECT_LE(ran.load(), static_cast<int>(items.size()));
  }
  for_each_item({}, 2, [](int64_t, int) { FAIL() << "no items, no calls"; });
}
