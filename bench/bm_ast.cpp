// Audio Spectrogram Transformer: ast-base encoder forward at batch 1 on 350 tokens (298 x 128
// input, stride 10/10), and a train step (forward + backward + AdamW) at batch 4; ast-tiny (146
// tokens) too. Args: threads. The train step's loss is mse(embedding, 0) + mse(logits, 0) (the
// PyTorch twin, bench/bm_ast_pytorch.py, does the same). The PyTorch figure goes beside these in
// bench/RESULTS.md, measured in the same session. The `_medium` twins run at
// MatmulPrecision::kMedium (bfloat16 matrix products, float32 sums), beside
// `bm_ast_pytorch.py --bf16` (torch.autocast bfloat16).
#include <benchmark/benchmark.h>

#include <map>
#include <memory>

#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/kernels/gemm.h"
#include "ipress/nn/ast.h"
#include "ipress/optim/adam.h"

namespace {
using namespace ipress;

nn::AST& model(const std::string& preset) {
  static std::map<std::string, std::shared_ptr<nn::AST>> cache;
  auto& m = cache[preset];
  if (!m) {
    Generator gen(0);
    m = std::make_shared<nn::AST>(nn::ast_preset(preset, 298, 128, 527), gen);
  }
  return *m;
}

using kernels::MatmulPrecision;

void forward(benchmark::State& state, const std::string& preset,
             MatmulPrecision precision = MatmulPrecision::kHighest) {
  const kernels::MatmulPrecisionScope scope(precision);
  set_num_threads(int(state.range(0)));
  nn::AST& m = model(preset);
  m.eval();
  Generator gen(1);
  Tensor x = randn({1, 298, 128}, gen);
  NoGradGuard ng;
  for (auto _ : state) {
    Tensor h = m.encode(x);
    benchmark::DoNotOptimize(h.data());
  }
  state.counters["tokens"] = double(m.config().num_tokens());
}

void train_step(benchmark::State& state, const std::string& preset,
                MatmulPrecision precision = MatmulPrecision::kHighest) {
  const kernels::MatmulPrecisionScope scope(precision);
  set_num_threads(int(state.range(0)));
  nn::AST& m = model(preset);
  m.train();
  Generator gen(2);
  Tensor x = randn({4, 298, 128}, gen);
  optim::AdamW opt(m.parameters(), optim::AdamWOptions{1e-5});
  auto step = [&] {
    opt.zero_grad();
    nn::AstOutput out = m.forward(x);
    Tensor loss = add(mse_loss(out.embedding, zeros_like(out.embedding)), mse_loss(out.logits, zeros_like(out.logits)));
    loss.backward();
    opt.step();
    benchmark::DoNotOptimize(loss.item());
  };
  // One untimed step first: it faults in every activation page and AdamW's moments (ast-base: a
  // 15-s first step against ~5.6 s in steady state), as PyTorch's twin script warms up too.
  step();
  for (auto _ : state) step();
}

void BM_ast_base_forward_b1(benchmark::State& s) { forward(s, "ast-base"); }
void BM_ast_base_train_step_b4(benchmark::State& s) { train_step(s, "ast-base"); }
void BM_ast_base_forward_b1_medium(benchmark::State& s) {
  forward(s, "ast-base", MatmulPrecision::kMedium);
}
void BM_ast_base_train_step_b4_medium(benchmark::State& s) {
  train_step(s, "ast-base", MatmulPrecision::kMedium);
}
void BM_ast_tiny_forward_b1(benchmark::State& s) { forward(s, "ast-tiny"); }
void BM_ast_tiny_train_step_b4(benchmark::State& s) { train_step(s, "ast-tiny"); }

}  // namespace

BENCHMARK(BM_ast_base_forward_b1)->Arg(1)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ast_base_train_step_b4)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ast_base_forward_b1_medium)->Arg(1)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ast_base_train_step_b4_medium)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ast_tiny_forward_b1)->Arg(1)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ast_tiny_train_step_b4)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
