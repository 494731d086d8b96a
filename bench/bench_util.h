#pragma once
// Shared by the kernels' bench/bm_*.cpp: seeded buffers, the GFLOPS counter, and the reference
// every table is read against: a plain Eigen product (Eigen's own GEMM rate) in the same run.
// gcc 12 reports false (maybe-)uninitialized warnings inside its AVX-512 intrinsics used by Eigen.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <benchmark/benchmark.h>
#include <omp.h>

#include <Eigen/Core>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <vector>

#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/kernels/conv.h"

namespace ipress::bench {

// The CLI's --conv-algorithm for the bench binaries: IPRESS_CONV_ALGORITHM=gemm runs the direct
// products instead of Winograd (the reference for it, with the same build).
// A bad value stops the binary with the message, before any benchmark runs.
inline const bool kConvAlgorithmFromEnv = [] {
  if (const char* v = std::getenv("IPRESS_CONV_ALGORITHM")) {
    try {
      kernels::set_conv_algorithm(kernels::parse_conv_algorithm(v));
    } catch (const std::exception& e) {
      std::fprintf(stderr, "IPRESS_CONV_ALGORITHM: %s\n", e.what());
      std::exit(2);
    }
  }
  return true;
}();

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

/// Eigen's product as a user would write it (row-major maps, threads via the OpenMP ICV).
/// Args: M, N, K, threads.
inline void BM_eigen_gemm(benchmark::State& state) {
  using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const int64_t M = state.range(0), N = state.range(1), K = state.range(2);
  omp_set_num_threads(static_cast<int>(state.range(3)));
  RowMat A = RowMat::Random(M, K), B = RowMat::Random(K, N), C(M, N);
  for (auto _ : state) {
    C.noalias() = A * B;
    benchmark::ClobberMemory();
  }
  report_gflops(state, 2.0 * M * N * K);
  omp_set_num_threads(omp_get_num_procs());
}

}  // namespace ipress::bench
