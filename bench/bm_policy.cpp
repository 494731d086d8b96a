// Policy::act latency per control step (issue #6 bench, quick preset): ResNet-18 GN + SpatialSoftmax
// on 108x144 crops of 120x160 frames, To = 2, U-Net (64,128,256), global cond 2 x (64 + 192), DDIM K.
// Each iteration is one closed-loop tick: a new frame joins the history of the previous one.
//   BM_act_cached:   the encoder cache (only the new frame is encoded)       -- ours
//   BM_act_uncached: both frames encoded every call (the previous path)      -- reference, same run
// Counters: latency_ms (mean wall time per act), encode_ms (of which the encoder), frames (encoded
// per call). Args: K, threads.
// BM_act_paper: the same for the paper preset (216x288 crops of 240x320, U-Net (256,512,1024),
// cond 2 x (64 + 768)), cached; BM_act_paper_medium at MatmulPrecision::kMedium, third argument 1: with the
// U-Net's convolutions on bfloat16 copies of their weights (nn::prepare_bf16_inference, as evaluate runs it). BM_train_augment_b64: the training batch's crop (+ colour jitter) cost, beside the train step.
#include <chrono>

#include "bench_util.h"
#include "ipress/ast/click_detector.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/diffusion/policy.h"
#include "ipress/eval/live_audio_ast.h"
#include "ipress/kernels/gemm.h"
#include "ipress/nn/conv.h"
#include "ipress/vision/color.h"
#include "ipress/vision/crop.h"

namespace {
using namespace ipress;

diffusion::PolicyConfig quick_policy() {
  diffusion::PolicyConfig c = diffusion::preset_config("quick", diffusion::Strategy::DeepFusionEmbedding, 120, 160, 192);
  c.crop_height = 108;
  c.crop_width = 144;
  return c;
}

// paper: 216x288 crops of 240x320 frames, U-Net (256,512,1024), global cond 2 x (64 + 768).
diffusion::PolicyConfig paper_policy() {
  return diffusion::preset_config("paper", diffusion::Strategy::DeepFusionEmbedding, 240, 320, 768);
}

void run_act(benchmark::State& state, bool cached, const diffusion::PolicyConfig& config = quick_policy(),
             bool bf16_weights = false) {
  set_num_threads(int(state.range(1)));
  Generator gen(3);
  diffusion::DiffusionPolicy policy(config, gen);
  policy.set_obs_cache(cached);
  if (bf16_weights) state.counters["bf16_convs"] = nn::prepare_bf16_inference(policy);
  std::vector<diffusion::ObsFrame> frames(8);
  for (auto& f : frames) {
    f.rgb.resize(size_t(config.image_height * config.image_width * 3));
    for (auto& b : f.rgb) b = uint8_t(gen.uniform_int(256));
    f.low_dim.assign(size_t(config.low_dim), 0.1f);
  }
  std::vector<diffusion::ObsFrame> hist = {frames[0]};
  policy.act(hist, gen, state.range(0));  // warm-up (allocator arena, first frame cached)
  double latency = 0, encode = 0, encoded = 0;
  size_t tick = 1;
  for (auto _ : state) {
    hist.push_back(frames[tick++ % frames.size()]);
    if (hist.size() > 2) hist.erase(hist.begin());
    const diffusion::ActResult r = policy.act(hist, gen, state.range(0));
    latency += r.latency_ms;
    encode += r.encode_ms;
    encoded += double(r.frames_encoded);
  }
  const double n = double(state.iterations());
  state.counters["latency_ms"] = latency / n;
  state.counters["encode_ms"] = encode / n;
  state.counters["frames"] = encoded / n;
}

// Training-batch image augmentation at batch 64 x To 2 = 128 frames of 120x160: random crop to
// 108x144 alone (reference) and followed by the policy's colour jitter (vision::policy_color_jitter).
void BM_train_augment_b64(benchmark::State& state) {  // Args: jitter on, threads
  set_num_threads(int(state.range(1)));
  Generator gen(5);
  Tensor images = uniform({128, 3, 120, 160}, 0.f, 1.f, gen);
  for (auto _ : state) {
    Tensor c = vision::random_crop(images, 108, 144, gen);
    if (state.range(0)) c = vision::color_jitter(c, vision::policy_color_jitter(), gen);
    benchmark::DoNotOptimize(c.data());
  }
}

// The live AST per control tick (eval/live_audio_ast.h): push 100 ms of 48-kHz mic, then fbank of the
// last 3 s + AST forward. Args: AST tstride (ast-tiny preset otherwise; 16 = preset, 10 = the
// pipeline's finer stride), threads. Counters: tokens, frontend_ms (window + fbank + normalise,
// timed on its own; the iteration time includes it twice: once alone, once inside compute()).
void BM_live_ast_tick(benchmark::State& state) {
  set_num_threads(int(state.range(1)));
  Generator gen(6);
  nn::AstConfig cfg = nn::ast_preset("ast-tiny", 298, 128, 1);
  cfg.tstride = state.range(0);
  nn::AST model(cfg, gen);
  const std::string path = "/tmp/bm_policy_ast_" + std::to_string(state.range(0)) + ".safetensors";
  ast::save_ast_checkpoint(path, model, {}, "click", {"pressed"}, 0);
  eval::LiveAst live(path, 0.05);
  std::vector<float> block(4800);
  for (auto& v : block) v = float(gen.normal(0, 0.01));
  live.reset(std::vector<float>(144000, 0.0f));
  double fbank_ms = 0;
  for (auto _ : state) {
    live.push(block);
    const auto t0 = std::chrono::steady_clock::now();
    benchmark::DoNotOptimize(live.audio().features().data());  // the frontend alone (timed apart)
    fbank_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(live.compute().logits.data());
  }
  state.counters["tokens"] = double(cfg.num_tokens());
  state.counters["frontend_ms"] = fbank_ms / double(state.iterations());
}

void BM_act_cached(benchmark::State& state) { run_act(state, true); }
void BM_act_uncached(benchmark::State& state) { run_act(state, false); }
void BM_act_paper(benchmark::State& state) { run_act(state, true, paper_policy()); }
// The same at MatmulPrecision::kMedium (bfloat16 inputs of the packed products, float32 sums).
void BM_act_paper_medium(benchmark::State& state) {
  const kernels::MatmulPrecisionScope medium(kernels::MatmulPrecision::kMedium);
  run_act(state, true, paper_policy(), /*bf16_weights=*/state.range(2) != 0);
}

}  // namespace

BENCHMARK(BM_act_cached)->Args({8, 1})->Args({16, 1})->Args({8, 2})->Args({16, 2})->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_act_uncached)->Args({8, 1})->Args({16, 1})->Args({8, 2})->Args({16, 2})->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_act_paper)->Args({8, 1})->Args({16, 1})->Args({8, 2})->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(6);
BENCHMARK(BM_act_paper_medium)->Args({8, 1, 0})->Args({8, 1, 1})->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime()->Iterations(6);
BENCHMARK(BM_live_ast_tick)->Args({16, 1})->Args({10, 1})->Args({10, 2})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_train_augment_b64)->Args({0, 2})->Args({1, 1})->Args({1, 2})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();
