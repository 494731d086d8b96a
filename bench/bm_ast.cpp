// Audio Spectrogram Transformer: ast-base encoder forward at batch 1 on 350 tokens (298 x 128
// input, stride 10/10), and a train step (forward + backward + AdamW) at batch 4; ast-tiny (146
// tokens) too, and the click detector's train step and validation forward at batch 8 (ast-tiny at
// time stride 6, 386 tokens) with every token or the summary tokens alone in the last layer. Args: threads. The train step's loss is mse(embedding, 0) + mse(logits, 0) (the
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

// The quick preset's click detector: ast-tiny at time stride 6 (386 tokens), one logit, and a
// batch of 8 windows. Args of its benchmarks: threads, and 0 for AstTokens::All or 1 for
// AstTokens::Summary (the last layer for the cls and distillation rows alone, what finetune-ast
// runs; the same bits, nn_ast_test).
struct ClickDetector {
  explicit ClickDetector(benchmark::State& state)
      : tokens(state.range(1) ? nn::AstTokens::Summary : nn::AstTokens::All), gen(3), model(config(), gen),
        x(randn({8, 298, 128}, gen)) {
    set_num_threads(int(state.range(0)));
  }
  static nn::AstConfig config() {
    nn::AstConfig c = nn::ast_preset("ast-tiny", 298, 128, 1);
    c.tstride = 6;
    return c;
  }
  nn::AstTokens tokens;
  Generator gen;
  nn::AST model;
  Tensor x;
};

// finetune-ast's step: BCE with logits (pos_weight 2), AdamW.
void BM_click_detector_train_step_b8(benchmark::State& state) {
  ClickDetector d(state);
  d.model.train();
  const Tensor y = from_vector({1, 0, 0, 1, 0, 1, 0, 0}, Shape{8, 1});
  const Tensor pos_weight = from_vector({2.f}, Shape{1});
  optim::AdamW opt(d.model.parameters(), optim::AdamWOptions{2e-4});
  auto step = [&] {
    opt.zero_grad();
    Tensor loss = bce_with_logits(d.model.forward(d.x, d.tokens).logits, y, pos_weight);
    loss.backward();
    opt.step();
    benchmark::DoNotOptimize(loss.item());
  };
  step();  // faults the activations and AdamW's moments in, untimed
  for (auto _ : state) step();
  state.counters["tokens"] = double(d.model.config().num_tokens());
}

// finetune-ast's validation pass: forward, no gradient.
void BM_click_detector_forward_b8(benchmark::State& state) {
  ClickDetector d(state);
  d.model.eval();
  NoGradGuard ng;
  for (auto _ : state) benchmark::DoNotOptimize(d.model.forward(d.x, d.tokens).logits.data());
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
BENCHMARK(BM_click_detector_train_step_b8)->Args({2, 0})->Args({2, 1})->Args({1, 1})->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_click_detector_forward_b8)->Args({2, 0})->Args({2, 1})->Args({1, 1})->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
