// Click-detector fine-tuning throughput in windows/s: one finetune-ast step (SpecAugment +
// normalise of each raw window, AST forward with the one-logit head, BCE-with-logits with
// pos_weight, backward, AdamW) at batch 8 (ast-tiny, time stride 16, 10 and the quick preset's 6)
// and batch 4 (ast-base). Args: threads. The PyTorch figure for the same model, batch and loss is
// `bench/bm_ast_pytorch.py --click` (the model cost dominates; window prep is < 1 %), measured in
// the same session and written beside these in bench/RESULTS.md.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>

#include "ipress/audio/ast_input.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/core/ops.h"
#include "ipress/nn/ast.h"
#include "ipress/optim/adam.h"

namespace {
using namespace ipress;

void finetune_step(benchmark::State& state, const std::string& preset, int64_t tstride, int64_t batch) {
  set_num_threads(int(state.range(0)));
  nn::AstConfig cfg = nn::ast_preset(preset, 298, 128, 1);
  if (tstride > 0) cfg.tstride = tstride;
  Generator gen(0);
  nn::AST m(cfg, gen);
  m.train();
  optim::AdamWOptions ao;
  ao.lr = 1e-4;
  optim::AdamW opt(m.parameters(), ao);
  std::vector<std::vector<float>> raw(static_cast<size_t>(batch), std::vector<float>(298 * 128));
  for (auto& r : raw)
    for (float& v : r) v = float(gen.normal(-6.0, 3.0));
  const Tensor pw = from_vector({60.0f}, Shape{1});
  std::vector<float> y(static_cast<size_t>(batch), 0.0f);
  y[0] = 1.0f;
  const Tensor target = from_vector(y, Shape{batch, 1});
  audio::NormStats ns;
  const auto step = [&] {
    Tensor x = empty(Shape{batch, 298, 128});
    for (int64_t i = 0; i < batch; ++i) {
      std::vector<float> w = raw[static_cast<size_t>(i)];
      audio::spec_augment(w, 128, 24, 48, gen);
      audio::normalise(w, ns);
      std::copy(w.begin(), w.end(), x.data() + i * 298 * 128);
    }
    opt.zero_grad();
    Tensor loss = bce_with_logits(m.forward(x).logits, target, pw);
    loss.backward();
    opt.step();
    return loss.item();
  };
  step();  // untimed warm-up: AdamW's moments and the allocator's cache exist from here on (as in PyTorch's timing)
  for (auto _ : state) benchmark::DoNotOptimize(step());
  state.counters["windows/s"] = benchmark::Counter(double(batch) * state.iterations(), benchmark::Counter::kIsRate);
  state.counters["tokens"] = double(cfg.num_tokens());
}

void BM_finetune_ast_tiny_b8(benchmark::State& s) { finetune_step(s, "ast-tiny", 0, 8); }
void BM_finetune_ast_tiny_t10_b8(benchmark::State& s) { finetune_step(s, "ast-tiny", 10, 8); }
void BM_finetune_ast_tiny_t6_b8(benchmark::State& s) { finetune_step(s, "ast-tiny", 6, 8); }  // the quick preset's
void BM_finetune_ast_base_b4(benchmark::State& s) { finetune_step(s, "ast-base", 0, 4); }

}  // namespace

BENCHMARK(BM_finetune_ast_tiny_b8)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_finetune_ast_tiny_t10_b8)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_finetune_ast_tiny_t6_b8)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond)->Iterations(5);
BENCHMARK(BM_finetune_ast_base_b4)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond)->Iterations(2);
BENCHMARK_MAIN();
