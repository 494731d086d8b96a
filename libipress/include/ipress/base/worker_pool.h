#pragma once
// Independent items (episodes, rollouts) on a few std::threads, each thread a worker with its own
// id, so that it can own a simulator or a policy. What collect and evaluate share.
#include <cstdint>
#include <functional>
#include <vector>

namespace ipress {

/// Calls work(item, worker) for every item, taken in order by min(threads, items) workers
/// (worker in [0, threads); threads <= 1 runs on the calling thread). The first exception stops
/// the workers from taking new items and is rethrown once all have returned.
void for_each_item(const std::vector<int64_t>& items, int threads, const std::function<void(int64_t item, int worker)>& work);

}  // namespace ipress
