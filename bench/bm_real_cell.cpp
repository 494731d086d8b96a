// The real cell's control loop timing (issue #23), with every device on this machine's real
// interfaces (tests/support/fake_real_cell.h: the loopback RTDE server at 500 Hz, a pty button
// firmware at 100 Hz + edges, ALSA's file plugin paced to the clock, a 30-fps MJPG file):
//   jitter       |interval between two step() returns - 100 ms| and the wake-up lateness against
//                the tick grid;
//   alignment    per tick: the camera frame's age at the tick, the microphone block's end against
//                the frame clock's frame at the tick (frames), the button's newest line age, and
//                RTDE samples per tick.
// One run = one episode of `ticks` control ticks with a policy that holds still and computes for
// `policy_ms` per act (0: instant; 60: a Diffusion Policy's DDIM step on these 2 cores). Counters
// are in milliseconds (or counts); the table in bench/RESULTS.md is this program's output.
// IPRESS_BM_TRACE=1 prints every tick (lateness, missed ticks, observation latency, call delay).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>
#include <vector>

#include "ipress/cell/rollout.h"
#include "ipress/real/real_cell.h"
#include "support/fake_real_cell.h"

namespace {

using ipress::testing::FakeRealCell;

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  const double f = pos - i;
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

struct Timed : ipress::cell::Policy {
  int policy_ms = 0, ticks = 0, calls = 0;
  std::vector<double> returned_s;  // when each observation reached the policy
  std::array<double, 3> act(const ipress::cell::Observation&) override {
    returned_s.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count());
    if (policy_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(policy_ms));
    ++calls;
    return {0, 0, 0};
  }
  bool finished() const override { return calls >= ticks; }
};

void BM_RealCellLoop(benchmark::State& state) {
  const int ticks = static_cast<int>(state.range(0));
  const int policy_ms = static_cast<int>(state.range(1));
  const std::string dir = "/tmp/ipress_bm_real_cell_" + std::to_string(getpid());
  FakeRealCell::Options fo;
  fo.video_seconds = ticks / 10 + 20;
  fo.audio_seconds = ticks / 10 + 20;
  FakeRealCell fake(dir, fo);
  ipress::real::RealCellConfig cfg = fake.config();
  cfg.camera.out_height = 240;
  cfg.camera.out_width = 320;
  ipress::real::RealCell cell(cfg);
  std::vector<double> interval_err_ms, late_ms, frame_age_ms, mic_offset, button_age_ms, wrench;
  for (auto _ : state) {
    Timed policy;
    policy.policy_ms = policy_ms;
    policy.ticks = ticks;
    ipress::cell::RolloutConfig rc;
    rc.time_limit_s = ticks / 10.0 + 5;
    try {
      const auto rec = ipress::cell::run_episode(cell, policy, {0.30, -0.20, FakeRealCell::kTopZ + 0.012}, 1, rc, "real");
      benchmark::DoNotOptimize(rec.mic.data());
      if (std::getenv("IPRESS_BM_TRACE"))
        for (const auto& t : cell.ticks()) std::fprintf(stderr, "late %.4f missed %d observe %.4f called %.4f\n", t.late_s, t.missed_ticks, t.observe_s, t.called_s);
    } catch (const std::exception& e) {
      for (size_t i = 1; i < policy.returned_s.size(); ++i)
        std::fprintf(stderr, "%zu %.4f\n", i, policy.returned_s[i] - policy.returned_s[i - 1]);
      for (const auto& t : cell.ticks()) std::fprintf(stderr, "late %.4f missed %d observe %.4f called %.4f\n", t.late_s, t.missed_ticks, t.observe_s, t.called_s);
      state.SkipWithError(e.what());
      return;
    }
    // the first observation is the reset's; intervals between the step() returns that followed
    for (size_t i = 2; i < policy.returned_s.size(); ++i)
      interval_err_ms.push_back(1000 * std::abs(policy.returned_s[i] - policy.returned_s[i - 1] - 0.1));
    for (const auto& t : cell.ticks()) {
      late_ms.push_back(1000 * t.late_s);
      frame_age_ms.push_back(1000 * t.frame_age_s);
      mic_offset.push_back(std::abs(t.mic_offset_frames));
      button_age_ms.push_back(1000 * t.button_age_s);
      wrench.push_back(t.wrench_samples);
    }
    state.counters["overruns"] = static_cast<double>(cell.stats().overruns);
    state.counters["mic_resyncs"] = static_cast<double>(cell.stats().mic_resyncs);
    state.counters["rtde_late"] = static_cast<double>(cell.arm().stats().late_packages);
  }
  state.counters["jitter_p50_ms"] = quantile(interval_err_ms, 0.5);
  state.counters["jitter_p99_ms"] = quantile(interval_err_ms, 0.99);
  state.counters["jitter_max_ms"] = quantile(interval_err_ms, 1.0);
  state.counters["late_p99_ms"] = quantile(late_ms, 0.99);
  state.counters["frame_age_p50_ms"] = quantile(frame_age_ms, 0.5);
  state.counters["frame_age_max_ms"] = quantile(frame_age_ms, 1.0);
  state.counters["mic_off_max_fr"] = quantile(mic_offset, 1.0);
  state.counters["button_age_max_ms"] = quantile(button_age_ms, 1.0);
  state.counters["ft_per_tick_min"] = quantile(wrench, 0.0);
  state.counters["ft_per_tick_p50"] = quantile(wrench, 0.5);
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

// 300 ticks = 30 s per run.
BENCHMARK(BM_RealCellLoop)->Args({300, 0})->Args({300, 60})->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
