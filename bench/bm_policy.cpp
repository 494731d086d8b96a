// Policy::act latency per control step (issue #6 bench, quick preset): ResNet-18 GN + SpatialSoftmax
// on 108x144 crops of 120x160 frames, To = 2, U-Net (64,128,256), global cond 2 x (64 + 192), DDIM K.
// Each iteration is one closed-loop tick: a new frame joins the history of the previous one.
//   BM_act_cached:   the encoder cache (only the new frame is encoded)       -- ours
//   BM_act_uncached: both frames encoded every call (the previous path)      -- reference, same run
// Counters: latency_ms (mean wall time per act), encode_ms (of which the encoder), frames (encoded
// per call). Args: K, threads.
#include "bench_util.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/diffusion/policy.h"

namespace {
using namespace ipress;

diffusion::PolicyConfig quick_policy() {
  diffusion::PolicyConfig c = diffusion::preset_config("quick", diffusion::Strategy::DeepFusionEmbedding, 120, 160, 192);
  c.crop_height = 108;
  c.crop_width = 144;
  return c;
}

void run_act(benchmark::State& state, bool cached) {
  set_num_threads(int(state.range(1)));
  Generator gen(3);
  diffusion::DiffusionPolicy policy(quick_policy(), gen);
  policy.set_obs_cache(cached);
  std::vector<diffusion::ObsFrame> frames(8);
  for (auto& f : frames) {
    f.rgb.resize(120 * 160 * 3);
    for (auto& b : f.rgb) b = uint8_t(gen.uniform_int(256));
    f.low_dim.assign(192, 0.1f);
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

void BM_act_cached(benchmark::State& state) { run_act(state, true); }
void BM_act_uncached(benchmark::State& state) { run_act(state, false); }

}  // namespace

BENCHMARK(BM_act_cached)->Args({8, 1})->Args({16, 1})->Args({8, 2})->Args({16, 2})->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_act_uncached)->Args({8, 1})->Args({16, 1})->Args({8, 2})->Args({16, 2})->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK_MAIN();
