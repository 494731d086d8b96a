#include "ipress/eval/rollouts.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "ipress/core/error.h"
#include "ipress/core/output_lock.h"
#include "ipress/core/progress.h"
#include "ipress/core/rng.h"
#include "ipress/data/collect.h"
#include "ipress/data/dataset.h"
#include "ipress/data/hdf5.h"
#include "ipress/kernels/gemm.h"
#include "ipress/sim/button.h"
#include "ipress/sim/sim_cell.h"

namespace fs = std::filesystem;

namespace ipress::eval {
namespace {

// Past --video-first K: every frame becomes its mean colour (1x1), so the file stays small but keeps
// the dataset layout (obs/wrist_rgb is (T,1,1,3)).
void shrink_frames(sim::EpisodeRecord& r) {
  const size_t px = static_cast<size_t>(r.image_height) * static_cast<size_t>(r.image_width);
  const size_t T = r.actions.size();
  std::vector<uint8_t> small(T * 3);
  for (size_t t = 0; t < T; ++t) {
    const uint8_t* f = r.wrist_rgb.data() + t * px * 3;
    for (int c = 0; c < 3; ++c) {
      uint64_t sum = 0;
      for (size_t p = 0; p < px; ++p) sum += f[p * 3 + c];
      small[t * 3 + c] = static_cast<uint8_t>((sum + px / 2) / std::max<size_t>(px, 1));
    }
  }
  r.wrist_rgb = std::move(small);
  r.image_height = 1;
  r.image_width = 1;
}

void check_output(const EvaluateOptions& opt) {
  if (opt.out.empty()) throw Error("evaluate: --out is required");
  std::error_code ec;
  if (fs::exists(opt.out, ec) && !opt.overwrite) throw Error(opt.out + ": already exists (pass --overwrite to replace it)");
  fs::path dir = fs::path(opt.out).parent_path();
  if (dir.empty()) dir = ".";
  if (!fs::is_directory(dir, ec)) throw Error(opt.out + ": output directory " + dir.string() + " does not exist");
}

}  // namespace

EvaluationSummary evaluate_policy(const EvaluateOptions& opt, const PolicyFactory& factory) {
  const auto t0 = std::chrono::steady_clock::now();
  if (opt.rollouts < 1) throw Error("evaluate: --rollouts must be >= 1, got " + std::to_string(opt.rollouts));
  if (opt.threads < 1) throw Error("evaluate: --threads must be >= 1, got " + std::to_string(opt.threads));
  if (opt.video_first < -1) throw Error("evaluate: --video-first must be >= 0 (or -1 = all), got " + std::to_string(opt.video_first));
  if (!factory) throw Error("evaluate: no policy given");
  check_output(opt);
  const OutputLock lock(opt.out, "evaluate");  // one writer per output
  sim::load_button_type(opt.cell.button_type);
  sim::validate_cell_config(opt.cell);
  sim::validate_expert_config(opt.expert);
  const std::string env = data::collection_env_json(opt.cell, opt.expert);
  sim::RolloutConfig rollout = opt.expert.rollout;
  rollout.end_when_retracted = true;

  const std::string tmp = opt.out + ".tmp";
  EvaluationSummary summary;
  summary.rollouts = opt.rollouts;
  std::vector<double> peaks;
  int64_t successes = 0;
  data::DatasetInfo info;
  info.kind = data::EpisodeKind::Rollouts;
  info.env_json = env;
  std::vector<std::string> names;

  std::error_code ec;
  try {
    data::h5::File file = data::h5::File::create(tmp);
    data::h5::Group data_group = file.create_group("data");

    ProgressBar bar("evaluate", opt.rollouts, "rollouts", opt.progress ? ProgressBar::Mode::Auto : ProgressBar::Mode::Quiet);
    // Finished rollouts wait here until all earlier ones are written (file order = index order).
    std::mutex mu;
    std::map<int64_t, sim::EpisodeRecord> ready;
    int64_t next_to_write = 0;
    std::atomic<int64_t> next{0};
    std::atomic<bool> failed{false};
    std::exception_ptr error;

    auto write_ready_locked = [&]() {
      while (!ready.empty() && ready.begin()->first == next_to_write) {
        sim::EpisodeRecord& r = ready.begin()->second;
        const std::string name = data::episode_name(data::EpisodeKind::Rollouts, next_to_write);
        const bool full = opt.video_first < 0 || next_to_write < opt.video_first;
        if (!full) shrink_frames(r);
        data::h5::Group g = data::write_episode(data_group, name, r);
        g.set_attr("time_to_press_s", r.press_step >= 0 ? r.press_step / r.control_rate_hz : -1.0);
        g.set_attr("images", std::string(full ? "full" : "mean_1x1"));
        if (next_to_write == 0) {
          info.control_rate_hz = r.control_rate_hz;
          info.mic_rate_hz = r.mic_rate_hz;
          info.ft_rate_hz = r.ft_rate_hz;
        }
        names.push_back(name);
        if (r.success) {
          ++successes;
          peaks.push_back(r.peak_fz_n);
        }
        summary.protective_stops += r.protective_stop ? 1 : 0;
        summary.timeouts += r.timeout ? 1 : 0;
        ready.erase(ready.begin());
        ++next_to_write;
      }
    };

    auto worker = [&](int w) {
      std::unique_ptr<sim::SimCell> cell;
      std::unique_ptr<sim::Policy> policy;
      while (!failed.load()) {
        const int64_t i = next.fetch_add(1);
        if (i >= opt.rollouts) return;
        try {
          if (!cell) cell = std::make_unique<sim::SimCell>(opt.cell);
          if (!policy) {
            policy = factory(*cell, w);
            if (!policy) throw Error("evaluate: the policy factory returned no policy");
          }
          const uint64_t seed = data::episode_seed(opt.seed, i);
          Generator g = Generator::derive(seed, 200);
          const auto start = sim::sample_start_pos(opt.expert, cell->button_top_pos(), g);
          sim::EpisodeRecord rec = sim::run_episode(*cell, *policy, start, seed, rollout, opt.cell.button_type);
          if (!std::isfinite(rec.peak_fz_n)) throw Error("evaluate: rollout " + std::to_string(i) + ": non-finite peak force");
          std::lock_guard<std::mutex> lock(mu);
          ready.emplace(i, std::move(rec));
          write_ready_locked();  // HDF5 calls only ever under mu
          // running success rate of the rollouts written so far (index order: thread-independent)
          if (next_to_write > 0)
            bar.set_status("SR " + std::to_string(successes) + "/" + std::to_string(next_to_write) + " " +
                           std::to_string((100 * successes + next_to_write / 2) / next_to_write) + "%");
          bar.advance();
        } catch (...) {
          std::lock_guard<std::mutex> lock(mu);
          if (!error) error = std::current_exception();
          failed = true;
        }
      }
    };
    const int n_threads = static_cast<int>(std::min<int64_t>(opt.threads, opt.rollouts));
    if (n_threads <= 1) {
      worker(0);
    } else {
      std::vector<std::thread> pool;
      for (int w = 0; w < n_threads; ++w) pool.emplace_back(worker, w);
      for (auto& t : pool) t.join();
    }
    if (error) std::rethrow_exception(error);
    if (next_to_write != opt.rollouts) throw Error("evaluate: internal error: not every rollout was written");

    summary.success = success_rate(successes, opt.rollouts);
    if (!peaks.empty()) summary.peak_fz = summarize(peaks);
    data::finish_dataset(file, info, names, {});
    data::h5::Group d = file.open_group("data");
    d.set_attr("policy", opt.policy_name);
    d.set_attr("strategy", opt.strategy);
    d.set_attr("seed", opt.seed);
    if (!opt.condition.empty()) d.set_attr("condition", opt.condition);
    if (!opt.training_seed.empty()) d.set_attr("training_seed", opt.training_seed);
    if (opt.audio_latency_effective_s >= 0) {
      d.set_attr("audio_latency_ms", 1000.0 * opt.audio_latency_s);
      d.set_attr("audio_latency_effective_ms", 1000.0 * opt.audio_latency_effective_s);
    }
    d.set_attr("rollouts", opt.rollouts);
    d.set_attr("matmul_precision", std::string(kernels::to_string(kernels::matmul_precision())));
    d.set_attr("successes", successes);
    d.set_attr("success_rate", summary.success.rate);
    d.set_attr("success_ci95_lower", summary.success.lower);
    d.set_attr("success_ci95_upper", summary.success.upper);
    d.set_attr("success_posterior_mean", summary.success.posterior_mean);
    d.set_attr("protective_stops", summary.protective_stops);
    d.set_attr("timeouts", summary.timeouts);
    if (summary.peak_fz) {
      d.set_attr("peak_fz_n_median", summary.peak_fz->median);
      d.set_attr("peak_fz_n_q1", summary.peak_fz->q1);
      d.set_attr("peak_fz_n_q3", summary.peak_fz->q3);
    } else {
      d.set_attr("peak_fz_note", std::string("no successful rollouts: peak force statistics undefined"));
    }
    file.close();
    summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    bar.finish(format_summary(opt.policy_name, summary) + " -> " + opt.out);
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
  fs::rename(tmp, opt.out, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw Error(opt.out + ": cannot rename " + tmp + " into place");
  }
  return summary;
}

EvaluationSummary evaluate_expert(EvaluateOptions options) {
  options.policy_name = "expert";
  options.strategy = "expert";
  const sim::ExpertConfig expert = options.expert;
  return evaluate_policy(options, [expert](sim::SimCell& cell, int) -> std::unique_ptr<sim::Policy> {
    return std::make_unique<sim::ExpertPolicy>(expert, cell.button_top_pos(), cell.control_rate_hz());
  });
}

std::string format_summary(const std::string& name, const EvaluationSummary& s) {
  char buf[512];
  std::string forces = "peak Fz undefined (no successful rollouts)";
  if (s.peak_fz) {
    std::snprintf(buf, sizeof buf, "peak Fz median %.2f N [q1 %.2f, q3 %.2f]", s.peak_fz->median, s.peak_fz->q1,
                  s.peak_fz->q3);
    forces = buf;
  }
  std::snprintf(buf, sizeof buf, "%s: %lld rollouts, SR %s, %s, %lld protective stops, %lld timeouts", name.c_str(),
                static_cast<long long>(s.rollouts), format_success_rate(s.success).c_str(), forces.c_str(),
                static_cast<long long>(s.protective_stops), static_cast<long long>(s.timeouts));
  return buf;
}

}  // namespace ipress::eval
