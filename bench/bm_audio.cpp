// Audio frontend on the paper's shapes: fbank of a 3-s window (48 000 samples at 16 kHz -> 298 x 128)
// and 48 -> 16 kHz resampling of that window's 144 000 mic samples, whole and in 100 ms blocks.
// Reference for the fbank: torchaudio.compliance.kaldi.fbank with AST's arguments, timed by hand in
// the same session (command in bench/RESULTS.md, "Audio").
#include <benchmark/benchmark.h>

#include <vector>

#include "ipress/audio/fbank.h"
#include "ipress/audio/resample.h"
#include "ipress/base/rng.h"

namespace {

std::vector<float> noise(size_t n) {
  ipress::Generator g(1);
  std::vector<float> x(n);
  for (float& v : x) v = static_cast<float>(g.uniform(-0.5, 0.5));
  return x;
}

void BM_fbank_3s(benchmark::State& state) {
  const std::vector<float> x = noise(48000);
  const ipress::audio::Fbank fb;  // built once, as a caller would
  std::vector<float> out(298 * 128);
  for (auto _ : state) {
    fb.compute_into(x.data(), x.size(), out.data());
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * 298);  // frames
}
BENCHMARK(BM_fbank_3s)->Unit(benchmark::kMicrosecond);

void BM_fbank_3s_with_setup(benchmark::State& state) {
  const std::vector<float> x = noise(48000);
  for (auto _ : state) benchmark::DoNotOptimize(ipress::audio::fbank(x));
  state.SetItemsProcessed(state.iterations() * 298);
}
BENCHMARK(BM_fbank_3s_with_setup)->Unit(benchmark::kMicrosecond);

void BM_resample_3s_48k_to_16k(benchmark::State& state) {
  const std::vector<float> x = noise(144000);
  for (auto _ : state) benchmark::DoNotOptimize(ipress::audio::resample(x, 48000.0, 16000.0));
  state.SetItemsProcessed(state.iterations() * 144000);  // input samples
}
BENCHMARK(BM_resample_3s_48k_to_16k)->Unit(benchmark::kMicrosecond);

void BM_resample_stream_100ms_block(benchmark::State& state) {
  const std::vector<float> x = noise(4800);
  ipress::audio::Resampler r(48000.0, 16000.0);
  std::vector<float> out;
  out.reserve(1 << 16);
  for (auto _ : state) {
    out.clear();
    r.process(x.data(), x.size(), out);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * 4800);
}
BENCHMARK(BM_resample_stream_100ms_block)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
