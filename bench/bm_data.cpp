// Speed of the microphone synthesis (simulated seconds per wall second), of writing one episode
// (gzip'd frames vs uncompressed, same run) and of `collect` end to end (episodes per minute at
// 240x320 on 1 and 2 threads, including the HDF5 merge).
//   build-data/bench/bm_data --benchmark_filter=mic|write     (seconds)
//   build-data/bench/bm_data --benchmark_filter=collect        (about a minute)
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "ipress/audio/microphone.h"
#include "ipress/base/rng.h"
#include "ipress/data/dataset.h"
#include "ipress/runs/collect.h"

namespace fs = std::filesystem;
using namespace ipress;

namespace {

fs::path bench_dir() {
  const fs::path p = fs::temp_directory_path() / ("ipress_bm_data_" + std::to_string(::getpid()));
  fs::create_directories(p);
  return p;
}

// 10 s of an episode streamed per 100-ms tick: motion, one contact with a snap and a release.
void BM_mic_synthesis(benchmark::State& state) {
  const bool full = state.range(0) != 0;
  audio::MicrophoneConfig cfg;
  if (!full) cfg.distractor_rate_hz = 0;
  const audio::ClickSound sound;
  const double seconds = 10.0;
  for (auto _ : state) {
    audio::Microphone mic(cfg, sound, 7);
    std::vector<float> out;
    out.reserve(static_cast<size_t>(seconds * 48000));
    for (int tick = 0; tick < 100; ++tick) {
      std::vector<audio::AcousticState> states;
      std::vector<audio::AcousticEvent> events;
      if (full) {
        for (int k = 0; k < 100; ++k) {
          audio::AcousticState s;
          s.time_s = tick * 0.1 + k * 0.001;
          s.eef_velocity_mps = {0.02 * std::sin(s.time_s), 0.0, -0.01};
          if (tick >= 50 && tick < 55) s.contact_force_n = 2.0, s.sliding_speed_mps = 0.001;
          states.push_back(s);
        }
        if (tick == 50) events.push_back({audio::AcousticEventKind::ContactOnset, 5.0, 0.006});
        if (tick == 52) events.push_back({audio::AcousticEventKind::Snap, 5.23, 1.0});
        if (tick == 55) events.push_back({audio::AcousticEventKind::Release, 5.51, 1.0});
      }
      mic.synthesize(states, events, (tick + 1) * 0.1, out);
    }
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["sim_s_per_wall_s"] = benchmark::Counter(seconds * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_mic_synthesis)->ArgName("full")->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

// Reference for the synthesis: just drawing the 4 Gaussian numbers per sample it needs.
void BM_mic_reference_normals(benchmark::State& state) {
  const double seconds = 10.0;
  for (auto _ : state) {
    Generator g(1);
    double acc = 0;
    for (int64_t i = 0; i < static_cast<int64_t>(seconds * 48000) * 4; ++i) acc += g.normal();
    benchmark::DoNotOptimize(acc);
  }
  state.counters["sim_s_per_wall_s"] = benchmark::Counter(seconds * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_mic_reference_normals)->Unit(benchmark::kMillisecond)->UseRealTime();

// One 70-step episode at 240x320 (noise-free synthetic frames with some structure) to a part file.
data::EpisodeRecord bench_episode() {
  Generator g(3);
  data::EpisodeRecord r;
  r.button_type = "tactile_12mm";
  const int T = 70, H = 240, W = 320;
  r.image_height = H;
  r.image_width = W;
  for (int t = 0; t < T; ++t) {
    r.actions.push_back({0.001f, 0.0f, -0.001f});
    r.eef_pos.push_back({0.0f, 0.0f, 0.05f});
    r.button_state.push_back(0);
  }
  r.wrist_rgb.resize(static_cast<size_t>(T) * H * W * 3);
  for (size_t i = 0; i < r.wrist_rgb.size(); ++i)
    r.wrist_rgb[i] = static_cast<uint8_t>(((i / 3) % W) / 3 + ((i / 3 / W) % H) / 4 + g.uniform_int(8));
  r.mic_preroll_samples = 144000;
  r.mic.resize(144000 + T * 4800);
  for (float& v : r.mic) v = static_cast<float>(std::round(g.normal(0, 0.002) * 8388608.0) / 8388608.0);
  r.wrench.resize(T * 100);
  for (auto& w : r.wrench)
    for (float& v : w) v = static_cast<float>(g.normal(0, 0.02));
  return r;
}

void BM_write_episode(benchmark::State& state) {
  const data::EpisodeRecord rec = bench_episode();
  data::StorageOptions storage;
  storage.image_gzip_level = static_cast<int>(state.range(0));
  const fs::path dir = bench_dir();
  const std::string path = (dir / "part.h5").string();
  for (auto _ : state) {
    data::h5::File f = data::h5::File::create(path);
    data::write_episode(f, "demo_0", rec, storage);
    f.close();
  }
  state.counters["episodes_per_min"] = benchmark::Counter(60.0 * state.iterations(), benchmark::Counter::kIsRate);
  state.counters["file_MB"] = static_cast<double>(fs::file_size(path)) / 1e6;
  fs::remove_all(dir);
}
BENCHMARK(BM_write_episode)->ArgName("gzip")->Arg(4)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_collect(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  const int episodes = 4;
  const fs::path dir = bench_dir();
  for (auto _ : state) {
    runs::CollectOptions o;
    o.episodes = episodes;
    o.out = (dir / "demos.h5").string();
    o.threads = threads;
    o.overwrite = true;
    o.progress = false;
    runs::collect(o);
  }
  state.counters["episodes_per_min"] =
      benchmark::Counter(60.0 * episodes * state.iterations(), benchmark::Counter::kIsRate);
  fs::remove_all(dir);
}
BENCHMARK(BM_collect)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kSecond)->UseRealTime()->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
