// Simulator throughput: physics alone, rendering alone (simulated seconds per wall second, one frame
// per 100-ms control tick) and expert demonstrations per minute at 240x320 on 1 and 2 threads (the
// goal for `collect` is >= 30 per minute on 2 threads). Reference in the same run: the physics
// rate is read against real time (1.0 = real time); rendering against the 10 Hz camera rate.
#include <benchmark/benchmark.h>

#include <thread>
#include <vector>

#include "ipress/sim/expert.h"
#include "ipress/sim/sim_cell.h"

using namespace ipress::sim;

namespace {

// Physics only (no camera, no audio): one iteration = one 100-ms control tick = 100 steps.
void BM_sim_physics(benchmark::State& state) {
  CellConfig c;
  c.render = false;
  c.synthesize_audio = false;
  SimCell cell(c);
  const auto top = cell.button_top_pos();
  cell.reset(1, {top[0], top[1], top[2] + 0.01});
  int k = 0;
  for (auto _ : state) {
    // press and release the button over and over (contacts, snap, limits all exercised)
    const double dz = (k++ % 40) < 20 ? -0.0007 : 0.0007;
    benchmark::DoNotOptimize(cell.step({0, 0, dz}));
  }
  state.counters["sim_s_per_wall_s"] = benchmark::Counter(0.1 * state.iterations(), benchmark::Counter::kIsRate);
}

// Rendering only: one iteration = one wrist frame of HxW (one control tick of video).
void BM_sim_render(benchmark::State& state) {
  CellConfig c;
  c.synthesize_audio = false;
  c.image_height = static_cast<int>(state.range(0));
  c.image_width = static_cast<int>(state.range(1));
  SimCell cell(c);
  const auto top = cell.button_top_pos();
  cell.reset(1, {top[0], top[1], top[2] + 0.02});
  std::vector<uint8_t> rgb;
  for (auto _ : state) {
    cell.render(rgb);
    benchmark::DoNotOptimize(rgb.data());
  }
  state.counters["sim_s_per_wall_s"] = benchmark::Counter(0.1 * state.iterations(), benchmark::Counter::kIsRate);
  state.counters["frames_per_s"] = benchmark::Counter(state.iterations(), benchmark::Counter::kIsRate);
}

// Full demonstrations (physics + 240x320 camera + microphone) as `collect` runs them: each thread
// owns a SimCell and runs 2 episodes per iteration.
void BM_expert_episodes(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  CellConfig c;
  const ExpertConfig e;
  std::vector<std::unique_ptr<SimCell>> cells;
  for (int t = 0; t < threads; ++t) cells.push_back(std::make_unique<SimCell>(c));
  uint64_t seed = 0;
  double sim_s = 0;
  for (auto _ : state) {
    std::vector<std::thread> pool;
    std::vector<double> sim_per_thread(threads, 0.0);
    for (int t = 0; t < threads; ++t)
      pool.emplace_back([&, t, base = seed + 2 * t] {
        for (uint64_t i = 0; i < 2; ++i)
          sim_per_thread[t] += run_expert_episode(*cells[t], e, base + i).actions.size() / 10.0;
      });
    for (auto& th : pool) th.join();
    for (double s : sim_per_thread) sim_s += s;
    seed += 2 * threads;
  }
  const double episodes = 2.0 * threads * state.iterations();
  state.counters["episodes_per_min"] = benchmark::Counter(60.0 * episodes, benchmark::Counter::kIsRate);
  state.counters["sim_s_per_episode"] = sim_s / episodes;
}

}  // namespace

BENCHMARK(BM_sim_physics)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_sim_render)->Args({240, 320})->Args({120, 160})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_expert_episodes)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

BENCHMARK_MAIN();
