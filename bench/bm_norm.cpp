// Layer norm (AST: 350 x 768 per sample, batch 1 and 4), group norm (ResNet-18-GN stage shapes,
// 32 groups, batch 8), batch norm (layer1 shape), softmax (attention rows), pooling (ResNet
// stem max pool), each forward and backward. These kernels are memory-bound, so besides
// GFLOPS (about 8 FLOP per element forward, 10 backward, a convention) we report GB/s of
// compulsory traffic (forward: read x, write y; backward: read x, dy, write dx).
// Args: shape index, threads.
#include "bench_util.h"
#include "ipress/kernels/naive.h"
#include "ipress/kernels/norm.h"
#include "ipress/kernels/pool.h"
#include "ipress/kernels/softmax.h"

namespace {
using ipress::bench::random_vec;
using ipress::bench::report_gflops;

void report_bytes(benchmark::State& state, double bytes) {
  state.counters["GB/s"] =
      benchmark::Counter(bytes * state.iterations() / 1e9, benchmark::Counter::kIsRate);
}

struct NCS {
  const char* name;
  int64_t N, C, S;
};
const NCS kGroupShapes[] = {{"gn_64x54x72", 8, 64, 54 * 72},
                            {"gn_128x27x36", 8, 128, 27 * 36},
                            {"gn_256x14x18", 8, 256, 14 * 18},
                            {"gn_512x7x9", 8, 512, 7 * 9}};

void BM_layer_norm(benchmark::State& state) {
  const int64_t R = 350 * state.range(0), D = 768;
  const bool backward = state.range(2) != 0;
  ipress::set_num_threads(static_cast<int>(state.range(1)));
  const auto x = random_vec(R * D, 1), g = random_vec(D, 2), b = random_vec(D, 3),
             dy = random_vec(R * D, 4);
  std::vector<float> y(R * D), m(R), r(R), dx(R * D), dg(D), db(D);
  ipress::kernels::layer_norm_forward(R, D, x.data(), g.data(), b.data(), 1e-5f, y.data(),
                                      m.data(), r.data());
  for (auto _ : state) {
    if (backward)
      ipress::kernels::layer_norm_backward(R, D, x.data(), g.data(), m.data(), r.data(),
                                           dy.data(), dx.data(), dg.data(), db.data());
    else
      ipress::kernels::layer_norm_forward(R, D, x.data(), g.data(), b.data(), 1e-5f, y.data(),
                                          m.data(), r.data());
    benchmark::ClobberMemory();
  }
  report_gflops(state, (backward ? 10.0 : 8.0) * R * D);
  report_bytes(state, (backward ? 12.0 : 8.0) * R * D);
  state.SetLabel(backward ? "backward" : "forward");
}

void BM_group_norm(benchmark::State& state) {
  const auto& sh = kGroupShapes[state.range(0)];
  const bool backward = state.range(2) != 0;
  ipress::set_num_threads(static_cast<int>(state.range(1)));
  const int64_t total = sh.N * sh.C * sh.S, G = 32;
  const auto x = random_vec(total, 1), g = random_vec(sh.C, 2), b = random_vec(sh.C, 3),
             dy = random_vec(total, 4);
  std::vector<float> y(total), m(sh.N * G), r(sh.N * G), dx(total), dg(sh.C), db(sh.C);
  ipress::kernels::group_norm_forward(sh.N, sh.C, sh.S, G, x.data(), g.data(), b.data(), 1e-5f,
                                      y.data(), m.data(), r.data());
  for (auto _ : state) {
    if (backward)
      ipress::kernels::group_norm_backward(sh.N, sh.C, sh.S, G, x.data(), g.data(), m.data(),
                                           r.data(), dy.data(), dx.data(), dg.data(), db.data());
    else
      ipress::kernels::group_norm_forward(sh.N, sh.C, sh.S, G, x.data(), g.data(), b.data(),
                                          1e-5f, y.data(), m.data(), r.data());
    benchmark::ClobberMemory();
  }
  report_gflops(state, (backward ? 10.0 : 8.0) * total);
  report_bytes(state, (backward ? 12.0 : 8.0) * total);
  state.SetLabel(std::string(sh.name) + (backward ? " backward" : " forward"));
}

void BM_batch_norm(benchmark::State& state) {
  const int64_t N = 8, C = 64, S = 54 * 72, total = N * C * S;
  const bool backward = state.range(1) != 0;
  ipress::set_num_threads(static_cast<int>(state.range(0)));
  const auto x = random_vec(total, 1), g = random_vec(C, 2), b = random_vec(C, 3),
             dy = random_vec(total, 4);
  std::vector<float> y(total), m(C), r(C), dx(total), dg(C), db(C);
  ipress::kernels::batch_norm_forward_train(N, C, S, x.data(), g.data(), b.data(), 1e-5f,
                                            y.data(), m.data(), r.data());
  for (auto _ : state) {
    if (backward)
      ipress::kernels::batch_norm_backward(N, C, S, x.data(), g.data(), m.data(), r.data(),
                                           dy.data(), dx.data(), dg.data(), db.data());
    else
      ipress::kernels::batch_norm_forward_train(N, C, S, x.data(), g.data(), b.data(), 1e-5f,
                                                y.data(), m.data(), r.data());
    benchmark::ClobberMemory();
  }
  report_gflops(state, (backward ? 10.0 : 8.0) * total);
  report_bytes(state, (backward ? 12.0 : 8.0) * total);
  state.SetLabel(backward ? "bn_64x54x72 backward" : "bn_64x54x72 forward");
}

void BM_softmax_rows(benchmark::State& state) {
  const int64_t R = 12 * 350 * state.range(0), D = 350;  // attention score rows
  ipress::set_num_threads(static_cast<int>(state.range(1)));
  const auto x = random_vec(R * D, 1);
  std::vector<float> y(R * D);
  for (auto _ : state) {
    ipress::kernels::softmax_forward(R, D, x.data(), y.data());
    benchmark::ClobberMemory();
  }
  report_bytes(state, 8.0 * R * D);
}

void BM_max_pool_stem(benchmark::State& state) {
  ipress::kernels::Pool2dShape s{8, 64, 108, 144, 3, 3, 2, 2, 1, 1};
  ipress::set_num_threads(static_cast<int>(state.range(0)));
  const auto x = random_vec(s.n * s.c * s.h * s.w, 1);
  std::vector<float> y(s.n * s.c * s.out_h() * s.out_w());
  std::vector<int64_t> am(y.size());
  const bool naive = state.range(1) != 0;  // the reference: the naive twin (1 thread)
  for (auto _ : state) {
    if (naive) ipress::kernels::max_pool2d_forward_naive(s, x.data(), y.data(), am.data());
    else ipress::kernels::max_pool2d_forward(s, x.data(), y.data(), am.data());
    benchmark::ClobberMemory();
  }
  report_bytes(state, 4.0 * x.size() + 12.0 * y.size());
  state.SetLabel(naive ? "naive twin" : "fast");
}

void BM_layer_norm_small(benchmark::State& state) {
  const bool naive = state.range(0) != 0;
  ipress::set_num_threads(1);
  const int64_t R = 64, D = 768;
  const auto x = random_vec(R * D, 1), g = random_vec(D, 2), b = random_vec(D, 3);
  std::vector<float> y(R * D), m(R), r(R);
  for (auto _ : state) {
    (naive ? ipress::kernels::layer_norm_forward_naive : ipress::kernels::layer_norm_forward)(
        R, D, x.data(), g.data(), b.data(), 1e-5f, y.data(), m.data(), r.data());
    benchmark::ClobberMemory();
  }
  report_gflops(state, 8.0 * R * D);
  state.SetLabel(naive ? "naive, 1 thread" : "fast, 1 thread");
}

BENCHMARK(ipress::bench::BM_eigen_gemm)->Args({2048, 2048, 2048, 2})->MeasureProcessCPUTime()->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_layer_norm)->ArgsProduct({{1, 4}, {2, 1}, {0, 1}})->MeasureProcessCPUTime()->UseRealTime()
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_group_norm)->ArgsProduct({{0, 1, 2, 3}, {2, 1}, {0, 1}})->MeasureProcessCPUTime()->UseRealTime()
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_batch_norm)->ArgsProduct({{2, 1}, {0, 1}})->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_softmax_rows)->ArgsProduct({{1}, {2, 1}})->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_max_pool_stem)->Args({2, 0})->Args({1, 0})->Args({1, 1})->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_layer_norm_small)->Arg(1)->Arg(0)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
