// Diffusion Policy workloads beside the PyTorch anchors (/work/shared/reference/pytorch-anchors.md):
// U-Net quick (64,128,256) (kernel 5, step embedding 128, T 16, Da 3, global cond 2 x (64 + 192))
// forward at batch 1, 8 denoising forwards with and without the FiLM split and a U-Net-only train step (forward + backward) at batch 64; a policy control
// step (act: ResNet-18 GN + SpatialSoftmax on To = 2 frames of 108x144 + DDIM K steps) for K = 8, 16;
// and an end-to-end train step at batch 64 (encoder on 128 frames + U-Net + AdamW), also at
// MatmulPrecision::kMedium. Args: threads.
#include <sys/resource.h>

#include "bench_util.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/diffusion/policy.h"
#include "ipress/kernels/gemm.h"
#include "ipress/nn/unet1d.h"
#include "ipress/optim/adam.h"

namespace {
using namespace ipress;

nn::Unet1dOptions quick_unet() {
  nn::Unet1dOptions o;
  o.input_dim = 3;
  o.global_cond_dim = 2 * (64 + 192);
  o.down_dims = {64, 128, 256};
  return o;
}

diffusion::PolicyConfig quick_policy() {
  diffusion::PolicyConfig c =
      diffusion::preset_config("quick", diffusion::Strategy::DeepFusionEmbedding, 120, 160, 192);
  c.crop_height = 108;
  c.crop_width = 144;
  return c;
}

long minor_faults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

void BM_unet_forward_b1(benchmark::State& state) {
  set_num_threads(int(state.range(0)));
  Generator gen(1);
  nn::ConditionalUnet1D unet(quick_unet(), gen);
  Tensor x = randn({1, 16, 3}, gen), cond = randn({1, 512}, gen), t = full({1}, 42.f);
  NoGradGuard ng;
  for (auto _ : state) benchmark::DoNotOptimize(unet.forward(x, t, cond).data());
  state.counters["params_M"] = double(unet.num_parameters()) / 1e6;
}

// K = 8 denoising forwards at batch 1 with one global condition: unsplit (the reference: every
// FiLM Linear on concat(step, global) each step) vs the FiLM split (precompute_global once, then
// only the step half per step, as DiffusionPolicy::sample does). Args: split, threads.
nn::Unet1dOptions paper_unet() {
  nn::Unet1dOptions o = quick_unet();
  o.global_cond_dim = 2 * (64 + 768);
  o.down_dims = {256, 512, 1024};
  return o;
}

void BM_unet_denoise8_b1(benchmark::State& state) {  // Args: split, threads, paper
  set_num_threads(int(state.range(1)));
  Generator gen(1);
  const nn::Unet1dOptions o = state.range(2) ? paper_unet() : quick_unet();
  nn::ConditionalUnet1D unet(o, gen);
  Tensor x = randn({1, 16, 3}, gen), cond = randn({1, o.global_cond_dim}, gen);
  NoGradGuard ng;
  for (auto _ : state) {
    if (state.range(0)) {
      const auto cache = unet.precompute_global(cond);
      for (int t = 0; t < 8; ++t) benchmark::DoNotOptimize(unet.forward(x, full({1}, float(12 * t)), cache).data());
    } else {
      for (int t = 0; t < 8; ++t) benchmark::DoNotOptimize(unet.forward(x, full({1}, float(12 * t)), cond).data());
    }
  }
  state.SetLabel(std::string(state.range(2) ? "paper, " : "quick, ") + (state.range(0) ? "FiLM split" : "unsplit (reference)"));
}

void BM_unet_train_step_b64(benchmark::State& state) {
  set_num_threads(int(state.range(0)));
  Generator gen(2);
  nn::ConditionalUnet1D unet(quick_unet(), gen);
  optim::AdamW opt(unet.parameters(), {1e-4, 0.95, 0.999, 1e-8, 1e-6});
  Tensor x = randn({64, 16, 3}, gen), cond = randn({64, 512}, gen), eps = randn({64, 16, 3}, gen);
  std::vector<float> tv(64);
  for (auto& v : tv) v = float(gen.uniform_int(100));
  Tensor t = from_vector(tv);
  for (auto _ : state) {
    opt.zero_grad();
    Tensor loss = mse_loss(unet.forward(x, t, cond), eps);
    loss.backward();
    opt.step();
  }
}

void BM_policy_act(benchmark::State& state) {  // Args: K, threads
  set_num_threads(int(state.range(1)));
  Generator gen(3);
  diffusion::DiffusionPolicy policy(quick_policy(), gen);
  std::vector<diffusion::ObsFrame> hist(2);
  for (auto& f : hist) {
    f.rgb.resize(120 * 160 * 3);
    for (auto& b : f.rgb) b = uint8_t(gen.uniform_int(256));
    f.low_dim.assign(192, 0.1f);
  }
  double latency = 0;
  for (auto _ : state) latency += policy.act(hist, gen, state.range(0)).latency_ms;
  state.counters["latency_ms"] = latency / double(state.iterations());
}

void policy_train_step_b64(benchmark::State& state, kernels::MatmulPrecision precision) {
  set_num_threads(int(state.range(0)));
  const kernels::MatmulPrecisionScope scope(precision);
  Generator gen(4);
  diffusion::DiffusionPolicy policy(quick_policy(), gen);
  optim::AdamW opt(policy.parameters(), {1e-4, 0.95, 0.999, 1e-8, 1e-6});
  diffusion::PolicyBatch b;
  b.images = uniform({128, 3, 120, 160}, 0.f, 1.f, gen);
  b.low_dim = randn({64, 2, 192}, gen);
  b.actions = randn({64, 16, 3}, gen);
  auto step = [&] {
    opt.zero_grad();
    policy.compute_loss(b, gen).backward();
    opt.step();
  };
  // Two untimed warm-up steps: the first maps every activation page and AdamW's moments (~2.4 GB,
  // page faults ~ the whole profile). The first step's parameter gradients become the leaves'
  // buffers (the autograd adopts a gradient nothing else holds); from the second step on they are
  // summed into those, and the backward's own gradient buffers come from the system once more
  // (4.6 k faults, 2 GB of huge pages cleared under glibc.malloc.hugetlb=1). After it, every step
  // reuses the caching allocator's blocks (0 faults). PyTorch's peer warms up once: its
  // allocator's pattern repeats from the first step (zero_grad frees its gradients).
  step();
  step();
  const long faults0 = minor_faults();
  for (auto _ : state) step();
  state.counters["page_faults_per_step"] = double(minor_faults() - faults0) / double(state.iterations());
}

void BM_policy_train_step_b64(benchmark::State& state) {
  policy_train_step_b64(state, kernels::MatmulPrecision::kHighest);
}
// The same step at --matmul-precision medium: bfloat16 inputs, float32 sums in every product
// except the low-dim projection's, which DiffusionPolicy keeps in float32.
void BM_policy_train_step_b64_medium(benchmark::State& state) {
  policy_train_step_b64(state, kernels::MatmulPrecision::kMedium);
}

}  // namespace

BENCHMARK(BM_unet_forward_b1)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime();
BENCHMARK(BM_unet_denoise8_b1)->Args({0, 1, 0})->Args({1, 1, 0})->Args({0, 2, 0})->Args({1, 2, 0})->Args({0, 1, 1})->Args({1, 1, 1})->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime();
BENCHMARK(BM_unet_train_step_b64)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->MinTime(2.0);
BENCHMARK(BM_policy_act)->Args({8, 1})->Args({16, 1})->Args({8, 2})->Args({16, 2})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_policy_train_step_b64)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(2);
BENCHMARK(BM_policy_train_step_b64_medium)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(2);
BENCHMARK_MAIN();
