// Fused attention forward / backward on AST shapes: 350 tokens, 768 = 12 heads x 64, batch 1
// and 4, next to Eigen's GEMM rate (same run) and the naive twin on a small shape.
// FLOP: forward 4*BH*L^2*64 (q k^T and P v); backward 2.5x forward (recomputed scores, dv, dp,
// dq, dk: 5 products of the same size). Args: batch, threads.
#include <cmath>

#include "bench_util.h"
#include "ipress/kernels/attention.h"
#include "ipress/kernels/naive.h"

namespace {
using ipress::bench::random_vec;
using ipress::bench::report_gflops;

constexpr int64_t kHeads = 12, kTokens = 350, kHeadDim = 64;

struct Buffers {
  int64_t BH, L, D;
  std::vector<float> q, k, v, out, lse, dout, dq, dk, dv;
  Buffers(int64_t bh, int64_t l, int64_t d)
      : BH(bh), L(l), D(d), q(random_vec(bh * l * d, 1)), k(random_vec(bh * l * d, 2)),
        v(random_vec(bh * l * d, 3)), out(bh * l * d), lse(bh * l), dout(random_vec(bh * l * d, 4)),
        dq(bh * l * d), dk(bh * l * d), dv(bh * l * d) {}
  void forward(bool naive) {
    const float scale = 1.0f / std::sqrt(float(D));
    if (naive)
      ipress::kernels::sdpa_forward_naive(BH, L, L, D, D, scale, q.data(), k.data(), v.data(),
                                          out.data(), lse.data());
    else
      ipress::kernels::sdpa_forward(BH, L, L, D, D, scale, q.data(), k.data(), v.data(),
                                    out.data(), lse.data());
  }
  void backward() {
    ipress::kernels::sdpa_backward(BH, L, L, D, D, 1.0f / std::sqrt(float(D)), q.data(), k.data(),
                                   v.data(), out.data(), lse.data(), dout.data(), dq.data(),
                                   dk.data(), dv.data());
  }
  double fwd_flops() const { return 4.0 * BH * L * L * D; }
};

void BM_sdpa_fwd(benchmark::State& state) {
  ipress::set_num_threads(static_cast<int>(state.range(1)));
  Buffers B(state.range(0) * kHeads, kTokens, kHeadDim);
  for (auto _ : state) {
    B.forward(false);
    benchmark::ClobberMemory();
  }
  report_gflops(state, B.fwd_flops());
}

void BM_sdpa_bwd(benchmark::State& state) {
  ipress::set_num_threads(static_cast<int>(state.range(1)));
  Buffers B(state.range(0) * kHeads, kTokens, kHeadDim);
  B.forward(false);
  for (auto _ : state) {
    B.backward();
    benchmark::ClobberMemory();
  }
  report_gflops(state, 2.5 * B.fwd_flops());
}

void BM_sdpa_fwd_small(benchmark::State& state) {
  const bool naive = state.range(0) != 0;
  ipress::set_num_threads(1);
  Buffers B(2, 128, 64);
  for (auto _ : state) {
    B.forward(naive);
    benchmark::ClobberMemory();
  }
  report_gflops(state, B.fwd_flops());
  state.SetLabel(naive ? "naive, 1 thread" : "fast, 1 thread");
}

BENCHMARK(ipress::bench::BM_eigen_gemm)->Args({2048, 2048, 2048, 2})->MeasureProcessCPUTime()->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_sdpa_fwd)->Args({1, 2})->Args({4, 2})->Args({1, 1})->MeasureProcessCPUTime()->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_sdpa_bwd)->Args({1, 2})->Args({4, 2})->Args({1, 1})->MeasureProcessCPUTime()->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_sdpa_fwd_small)->Arg(1)->Arg(0)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
