// The op layer's overhead and the caching allocator, each next to its reference in the same run:
// - alloc/touch/free of an activation-sized block through cached_allocate vs aligned_alloc
//   (fresh pages are mapped and zeroed by the kernel on first touch; Args: MiB).
// - one ResNet-18 layer1 block piece, conv3x3(64->64) + batch_norm + relu at batch 8, 54x72,
//   forward + backward through the Tensor ops (allocation, tape, broadcasting) vs the same
//   kernels called directly on preallocated buffers. Args: threads.
// - AdamW's update of 4 Mi parameters (the quick policy has 5.2 M, its ast-tiny detector 5.7 M;
//   28 bytes of traffic per element) through optim::adam_update vs the plain loop it replaced.
//   Args: threads.
#include <cmath>
#include <cstdlib>
#include <cstring>

#include "bench_util.h"
#include "ipress/core/allocator.h"
#include "ipress/core/ops.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/norm.h"
#include "ipress/optim/adam.h"

namespace {
using ipress::bench::random_vec;
using ipress::bench::report_gflops;

void touch_pages(void* p, size_t bytes) {
  char* c = static_cast<char*>(p);
  for (size_t i = 0; i < bytes; i += 4096) c[i] = 1;
  benchmark::DoNotOptimize(c);
}

void BM_alloc_cached(benchmark::State& state) {
  const size_t bytes = size_t(state.range(0)) << 20;
  for (auto _ : state) {
    void* p = ipress::cached_allocate(bytes);
    touch_pages(p, bytes);
    ipress::cached_free(p, bytes);
  }
  state.SetBytesProcessed(int64_t(bytes) * state.iterations());
}

void BM_alloc_system(benchmark::State& state) {
  const size_t bytes = size_t(state.range(0)) << 20;
  for (auto _ : state) {
    void* p = std::aligned_alloc(64, bytes);
    touch_pages(p, bytes);
    std::free(p);
  }
  state.SetBytesProcessed(int64_t(bytes) * state.iterations());
}

constexpr int64_t N = 8, C = 64, H = 54, W = 72;
ipress::kernels::Conv2dShape block_shape() {
  ipress::kernels::Conv2dShape s{N, C, H, W, C, 3, 3};
  s.pad_h = s.pad_w = 1;
  return s;
}
// conv forward 2*N*C*C*9*H*W, backward twice that (data and weight gradients).
double block_flops() { return 3.0 * 2 * N * C * C * 9 * H * W; }

void BM_block_ops(benchmark::State& state) {
  ipress::set_num_threads(int(state.range(0)));
  ipress::Generator g(1);
  ipress::Tensor x = ipress::uniform({N, C, H, W}, -1, 1, g).set_requires_grad();
  ipress::Tensor w = ipress::uniform({C, C, 3, 3}, -0.05f, 0.05f, g).set_requires_grad();
  ipress::Tensor gamma = ipress::ones({C}).set_requires_grad(), beta = ipress::zeros({C}).set_requires_grad();
  ipress::Tensor rm = ipress::zeros({C}), rv = ipress::ones({C});
  ipress::Tensor dy = ipress::uniform({N, C, H, W}, -1, 1, g);
  for (auto _ : state) {
    ipress::Tensor y = ipress::relu(ipress::batch_norm(ipress::conv2d(x, w, ipress::Tensor(), 1, 1),
                                                       gamma, beta, rm, rv, true));
    y.backward(dy);
    for (ipress::Tensor* p : {&x, &w, &gamma, &beta}) p->zero_grad();
  }
  report_gflops(state, block_flops());
  ipress::set_num_threads(0);
}

void BM_block_kernels(benchmark::State& state) {
  ipress::set_num_threads(int(state.range(0)));
  const auto s = block_shape();
  const int64_t n = N * C * H * W;
  const auto x = random_vec(n, 1), w = random_vec(C * C * 9, 2), dy = random_vec(n, 3);
  std::vector<float> gamma(C, 1.f), beta(C, 0.f), conv(n), bn(n), y(n), mean(C), rstd(C),
      dbn(n), dconv(n), dx(n), dw(C * C * 9), dg(C), db(C);
  for (auto _ : state) {
    ipress::kernels::conv2d_forward(s, x.data(), w.data(), nullptr, conv.data());
    ipress::kernels::batch_norm_forward_train(N, C, H * W, conv.data(), gamma.data(), beta.data(),
                                              1e-5f, bn.data(), mean.data(), rstd.data());
    for (int64_t i = 0; i < n; ++i) y[i] = bn[i] > 0 ? bn[i] : 0;
    for (int64_t i = 0; i < n; ++i) dbn[i] = bn[i] > 0 ? dy[i] : 0;
    ipress::kernels::batch_norm_backward(N, C, H * W, conv.data(), gamma.data(), mean.data(),
                                         rstd.data(), dbn.data(), dconv.data(), dg.data(), db.data());
    ipress::kernels::conv2d_backward(s, x.data(), w.data(), dconv.data(), dx.data(), dw.data(),
                                     nullptr);
    benchmark::ClobberMemory();
  }
  report_gflops(state, block_flops());
  ipress::set_num_threads(0);
}

// Activations on an AST-base MLP hidden tensor (350 tokens x 3072, batch 1), forward only:
// the ops (vectorised, OpenMP over 2 threads when available) vs a plain std:: loop, 1 thread.
// Args: 0 gelu, 1 mish; threads.
constexpr int64_t kActN = 350 * 3072;
void BM_activation_ops(benchmark::State& state) {
  ipress::set_num_threads(int(state.range(1)));
  ipress::Generator g(2);
  ipress::Tensor x = ipress::uniform({kActN}, -4, 4, g);
  for (auto _ : state) {
    ipress::Tensor y = state.range(0) == 0 ? ipress::gelu(x) : ipress::mish(x);
    benchmark::DoNotOptimize(y.data());
  }
  state.SetItemsProcessed(kActN * state.iterations());
  state.SetLabel(state.range(0) == 0 ? "gelu" : "mish");
  ipress::set_num_threads(0);
}

void BM_activation_scalar_reference(benchmark::State& state) {
  const auto x = random_vec(kActN, 2);
  std::vector<float> y(kActN);
  for (auto _ : state) {
    if (state.range(0) == 0) {
      for (int64_t i = 0; i < kActN; ++i) y[i] = 0.5f * x[i] * (1.f + std::erf(x[i] * 0.70710678f));
    } else {
      for (int64_t i = 0; i < kActN; ++i) y[i] = x[i] * std::tanh(std::log1p(std::exp(x[i])));
    }
    benchmark::DoNotOptimize(y.data());
  }
  state.SetItemsProcessed(kActN * state.iterations());
  state.SetLabel(state.range(0) == 0 ? "gelu" : "mish");
}

// AdamW (lr 1e-4, wd 1e-6 as train-policy) on kAdamN parameters with random gradients.
constexpr int64_t kAdamN = int64_t(4) << 20;
struct AdamBuffers {
  std::vector<float> p = random_vec(kAdamN, 3), g = random_vec(kAdamN, 4), m = random_vec(kAdamN, 5),
                     v = random_vec(kAdamN, 6);
  AdamBuffers() {
    for (float& x : v) x = x * x;  // second moments are not negative
  }
};
constexpr ipress::optim::AdamOptions kAdamW{1e-4, 0.95, 0.999, 1e-8, 1e-6, true};

void report_adam(benchmark::State& state) {
  state.SetItemsProcessed(kAdamN * state.iterations());
  state.counters["GB/s"] = benchmark::Counter(28.0 * double(kAdamN) * double(state.iterations()),
                                              benchmark::Counter::kIsRate, benchmark::Counter::kIs1000);
}

void BM_adamw_update(benchmark::State& state) {
  ipress::set_num_threads(int(state.range(0)));
  AdamBuffers b;
  int64_t step = 1;
  for (auto _ : state) {
    ipress::optim::adam_update(b.p.data(), b.g.data(), b.m.data(), b.v.data(), kAdamN, step++, kAdamW);
    benchmark::ClobberMemory();
  }
  report_adam(state);
  ipress::set_num_threads(0);
}

// The loop adam_update was before it was vectorised (GCC kept it scalar: sqrtf's errno path), 1 thread.
void BM_adamw_scalar_reference(benchmark::State& state) {
  AdamBuffers b;
  const ipress::optim::AdamOptions& o = kAdamW;
  int64_t step = 1;
  for (auto _ : state) {
    const double bc1 = 1.0 - std::pow(o.beta1, double(step)), bc2s = std::sqrt(1.0 - std::pow(o.beta2, double(step)));
    ++step;
    const float step_size = float(o.lr / bc1), b1 = float(o.beta1), b2 = float(o.beta2);
    const float c1 = float(1.0 - o.beta1), c2 = float(1.0 - o.beta2), eps = float(o.eps), bc2 = float(bc2s);
    const float decay = float(1.0 - o.lr * o.weight_decay);
    float *p = b.p.data(), *m = b.m.data(), *v = b.v.data();
    const float* g = b.g.data();
    for (int64_t i = 0; i < kAdamN; ++i) {
      p[i] *= decay;
      m[i] = m[i] * b1 + c1 * g[i];
      v[i] = v[i] * b2 + c2 * g[i] * g[i];
      p[i] -= step_size * (m[i] / (std::sqrt(v[i]) / bc2 + eps));
    }
    benchmark::ClobberMemory();
  }
  report_adam(state);
}

}  // namespace

BENCHMARK(BM_activation_ops)->Args({0, 1})->Args({0, 2})->Args({1, 1})->Args({1, 2})->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_activation_scalar_reference)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_alloc_cached)->Arg(8)->Arg(64)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_alloc_system)->Arg(8)->Arg(64)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_block_ops)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_adamw_update)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_adamw_scalar_reference)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_block_kernels)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();
