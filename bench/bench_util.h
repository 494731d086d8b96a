#pragma once
// Shared by the kernels' bench/bm_*.cpp: seeded buffers and the GFLOPS counter.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <vector>

#include "ipress/core/rng.h"

namespace ipress::bench {

inline std::vector<float> random_vec(int64_t n, uint64_t seed) {
  Generator g(seed);
  std::vector<float> v(static_cast<std::size_t>(n));
  for (auto& x : v) x = static_cast<float>(g.uniform(-1.0, 1.0));
  return v;
}

/// Reports flops_per_iteration as a rate "GFLOPS" (10^9 FLOP per second of real time).
inline void report_gflops(benchmark::State& state, double flops_per_iteration) {
  state.counters["GFLOPS"] = benchmark::Counter(flops_per_iteration * state.iterations() / 1e9,
                                                benchmark::Counter::kIsRate);
}

}  // namespace ipress::bench
