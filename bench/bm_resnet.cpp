// nn::ResNet18 end to end (compare with scripts in bench/RESULTS.md, ResNet section, which time
// torchvision's resnet18 the same way with Debian's PyTorch in the same run):
//   BM_resnet_train_step  BatchNorm, classifier (1000), batch 8, 3x216x288: forward in train mode,
//                         cross-entropy, backward, Adam step (zero_grad first); one warm-up
//                         step, then 3 timed (PyTorch's script: 2 warm-up, median of 5).
//   BM_resnet_forward     BatchNorm, classifier, eval mode, no grad, batch 1: 216x288 and 96x128.
//   BM_resnet_gn_spatial  GroupNorm + SpatialSoftmax(32) + Linear(64,64) (Diffusion Policy's
//                         encoder), eval, no grad, batch 1: 108x144 (quick preset) and 216x288.
//   BM_resnet_train_step_medium  the train step at MatmulPrecision::kMedium (bfloat16 matrix
//                         products, float32 sums; bm_resnet_pytorch.py --bf16 is its twin).
// Args: (height, width, threads). Real time, and process CPU time, as the other benches.
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <algorithm>
#include <vector>

#include "bench_util.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/kernels/gemm.h"
#include "ipress/nn/resnet.h"
#include "ipress/optim/adam.h"

namespace {
using namespace ipress;

long minor_faults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

void train_step(benchmark::State& state, kernels::MatmulPrecision precision) {
  const kernels::MatmulPrecisionScope scope(precision);
  set_num_threads(int(state.range(2)));
  Generator gen(0);
  nn::ResNet18 model({nn::ResNetNorm::BatchNorm, nn::ResNetHead::Classifier}, gen);
  model.train();
  optim::Adam adam(model.parameters(), {});
  const Tensor x = randn({8, 3, state.range(0), state.range(1)}, gen);
  const std::vector<int64_t> targets = {1, 7, 42, 999, 0, 3, 500, 77};
  const auto step = [&] {
    adam.zero_grad();
    Tensor loss = cross_entropy(model.forward(x), targets);
    loss.backward();
    adam.step();
    return loss.item();
  };
  step();  // warm-up: Adam moments and the allocator's cache exist from here on, as in PyTorch's timing
  const long faults0 = minor_faults();
  for (auto _ : state) benchmark::DoNotOptimize(step());
  // Page faults per timed step (first touches of memory the process had not mapped, or had
  // given back): 0 in steady state when every buffer is reused.
  state.counters["faults_per_step"] =
      double(minor_faults() - faults0) / double(std::max<int64_t>(1, state.iterations()));
  set_num_threads(0);
}

void BM_resnet_train_step(benchmark::State& state) {
  train_step(state, kernels::MatmulPrecision::kHighest);
}
void BM_resnet_train_step_medium(benchmark::State& state) {
  train_step(state, kernels::MatmulPrecision::kMedium);
}

void run_forward(benchmark::State& state, const nn::ResNet18Options& options) {
  set_num_threads(int(state.range(2)));
  Generator gen(0);
  nn::ResNet18 model(options, gen);
  model.eval();
  const Tensor x = randn({1, 3, state.range(0), state.range(1)}, gen);
  NoGradGuard no_grad;
  model.forward(x);  // warm-up
  for (auto _ : state) {
    Tensor y = model.forward(x);
    benchmark::DoNotOptimize(y.data()[0]);
  }
  set_num_threads(0);
}

void BM_resnet_forward(benchmark::State& state) {
  run_forward(state, {nn::ResNetNorm::BatchNorm, nn::ResNetHead::Classifier});
}

void BM_resnet_gn_spatial(benchmark::State& state) {
  run_forward(state, {nn::ResNetNorm::GroupNorm, nn::ResNetHead::SpatialSoftmax});
}

}  // namespace

BENCHMARK(BM_resnet_train_step)->Args({216, 288, 2})->Unit(benchmark::kMillisecond)
    ->UseRealTime()->MeasureProcessCPUTime()->Iterations(3);
BENCHMARK(BM_resnet_train_step_medium)->Args({216, 288, 2})->Unit(benchmark::kMillisecond)
    ->UseRealTime()->MeasureProcessCPUTime()->Iterations(3);
BENCHMARK(BM_resnet_forward)->Args({216, 288, 1})->Args({216, 288, 2})->Args({96, 128, 1})
    ->Args({96, 128, 2})->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime();
BENCHMARK(BM_resnet_gn_spatial)->Args({108, 144, 1})->Args({108, 144, 2})->Args({216, 288, 1})
    ->Args({216, 288, 2})->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime();
BENCHMARK_MAIN();
