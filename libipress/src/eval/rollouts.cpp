#include "ipress/eval/rollouts.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <vector>

#include "ipress/base/interrupt.h"
#include "ipress/base/error.h"
#include "ipress/base/progress.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/base/worker_pool.h"
#include "ipress/data/dataset.h"
#include "ipress/base/dist.h"
#include "ipress/data/episode_store.h"
#include "ipress/data/hdf5.h"
#include "ipress/kernels/gemm.h"
#include "ipress/runs/collect.h"
#include "ipress/sim/button.h"
#include "ipress/sim/sim_cell.h"

namespace fs = std::filesystem;

namespace ipress::eval {
namespace {

// Past --video-first K: every frame becomes its mean colour (1x1), so the file stays small but keeps
// the dataset layout (obs/wrist_rgb is (T,1,1,3)).
void shrink_frames(data::EpisodeRecord& r) {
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

// Everything that decides the rollouts' content: resuming reuses only the parts of an identical run.
std::string identity_json(const EvaluateOptions& o, const std::string& env) {
  nlohmann::json run;
  run["env"] = nlohmann::json::parse(env);
  run["schema_version"] = data::kSchemaVersion;
  run["seed"] = o.seed;
  run["rollouts"] = o.rollouts;
  run["video_first"] = o.video_first;
  run["policy"] = o.policy_identity;
  run["policy_name"] = o.policy_name;
  run["strategy"] = o.strategy;
  run["condition"] = o.condition;
  run["training_seed"] = o.training_seed;
  run["audio_latency_s"] = o.audio_latency_ms / 1000.0;
  run["inference_steps"] = o.inference_steps;
  run["ddpm"] = o.ddpm;
  run["matmul_precision"] = std::string(kernels::to_string(kernels::matmul_precision()));
  return run.dump();
}

// The /data attributes of an evaluation file (datasets/SCHEMA.md).
void write_evaluation_attrs(data::h5::Group d, const EvaluateOptions& opt, int64_t successes, const EvaluationSummary& summary) {
  d.set_attr("policy", opt.policy_name);
  d.set_attr("strategy", opt.strategy);
  d.set_attr("seed", opt.seed);
  if (!opt.condition.empty()) d.set_attr("condition", opt.condition);
  if (!opt.training_seed.empty()) d.set_attr("training_seed", opt.training_seed);
  if (opt.audio_latency_effective_s >= 0) {
    d.set_attr("audio_latency_ms", opt.audio_latency_ms);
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
}

constexpr const char* kAstSeparator = " ast ";

}  // namespace

std::string policy_identity(const std::string& policy_hash, const std::string& ast_hash) {
  return ast_hash.empty() ? policy_hash : policy_hash + kAstSeparator + ast_hash;
}

std::string identity_ast_hash(const std::string& identity) {
  const std::string sep = kAstSeparator;
  const size_t at = identity.find(sep);
  return at == std::string::npos ? std::string() : identity.substr(at + sep.size());
}

EvaluationSummary evaluate_policy(const EvaluateOptions& opt, const PolicyFactory& factory) {
  const auto t0 = std::chrono::steady_clock::now();
  if (opt.rollouts < 1) throw Error("evaluate: --rollouts must be >= 1, got " + std::to_string(opt.rollouts));
  if (opt.threads < 1) throw Error("evaluate: --threads must be >= 1, got " + std::to_string(opt.threads));
  if (opt.video_first < -1) throw Error("evaluate: --video-first must be >= 0 (or -1 = all), got " + std::to_string(opt.video_first));
  if (!factory) throw Error("evaluate: no policy given");
  const bool real = static_cast<bool>(opt.backend.make);
  if (!real) {
    sim::load_button_type(opt.cell.button_type);
    sim::validate_cell_config(opt.cell);
  }
  sim::validate_expert_config(opt.expert);
  const std::string env = real ? opt.backend.env(opt) : runs::collection_env_json(opt.cell, opt.expert);
  const std::string button_type = real ? opt.backend.button_type : opt.cell.button_type;
  cell::RolloutConfig rollout = opt.expert.rollout;
  rollout.end_when_retracted = true;

  data::EpisodeStoreOptions so;
  so.out = opt.out;
  so.kind = data::EpisodeKind::Rollouts;
  so.episodes = opt.rollouts;
  so.identity_json = identity_json(opt, env);
  so.resume = opt.resume;
  so.overwrite = opt.overwrite;
  so.what = "evaluate";
  // checks the output, takes its lock, reuses or clears the parts (under MPI: rank 0's)
  std::unique_ptr<data::EpisodeStore> store;
  if (dist::is_root()) store = std::make_unique<data::EpisodeStore>(so);
  const data::EpisodeRun run = data::share_episode_run(store.get());
  EvaluationSummary summary;
  summary.rollouts = opt.rollouts;
  std::vector<double> peaks;
  int64_t successes = 0;
  auto count = [&](int64_t, const data::h5::Group& g) {
    if (g.attr_bool("success")) {
      ++successes;
      peaks.push_back(g.attr_double("peak_fz"));
    }
    summary.protective_stops += g.attr_bool("protective_stop") ? 1 : 0;
    summary.timeouts += g.attr_bool("timeout") ? 1 : 0;
  };
  auto conclude = [&] {
    summary.success = success_rate(successes, opt.rollouts);
    if (!peaks.empty()) summary.peak_fz = summarize(peaks);
  };
  if (run.complete) {
    if (!store) return summary;
    store->visit_existing(count);
    conclude();
    std::fprintf(stderr, "evaluate: %s is complete already (made with these settings): nothing to do\n%s\n", opt.out.c_str(),
                 format_summary(opt.policy_name, summary).c_str());
    return summary;
  }

  ProgressBar bar("evaluate", opt.rollouts, "rollouts", opt.progress ? ProgressBar::Mode::Auto : ProgressBar::Mode::Quiet);
  if (run.resumed > 0) bar.advance(run.resumed, false);
  const int workers = static_cast<int>(std::min<int64_t>(opt.threads, std::max<int64_t>(1, static_cast<int64_t>(run.todo.size()))));
  // The rollouts in parallel share --threads: each one's kernels get threads / workers (the
  // kernels' default is every core, so two workers, or the pipeline's two evaluations at once,
  // each ran two-thread kernels on two cores). Forward kernels give the same bits on any count.
  const ThreadCountScope kernel_threads(std::max(1, opt.threads / workers));
  std::vector<std::unique_ptr<cell::Cell>> cells(static_cast<size_t>(workers));
  std::vector<std::unique_ptr<cell::Policy>> policies(static_cast<size_t>(workers));
  int64_t done = 0, done_successes = 0;  // this attempt's, for the bar
  auto produce = [&](int64_t i, int w) {
    std::unique_ptr<cell::Cell>& cell = cells[static_cast<size_t>(w)];
    std::unique_ptr<cell::Policy>& policy = policies[static_cast<size_t>(w)];
    if (!cell) cell = real ? opt.backend.make(opt, w) : std::make_unique<sim::SimCell>(opt.cell);
    if (!policy) {
      policy = factory(*cell, w);
      if (!policy) throw Error("evaluate: the policy factory returned no policy");
    }
    const uint64_t seed = runs::episode_seed(opt.seed, i);
    Generator g = Generator::derive(seed, 200);
    const auto start = sim::sample_start_pos(opt.expert, cell->button_top_pos(), g);
    data::EpisodeRecord rec = cell::run_episode(*cell, *policy, start, seed, rollout, button_type);
    if (!std::isfinite(rec.peak_fz_n)) throw Error("evaluate: rollout " + std::to_string(i) + ": non-finite peak force");
    const bool full = opt.video_first < 0 || i < opt.video_first;
    if (!full) shrink_frames(rec);
    const double time_to_press_s = rec.press_step >= 0 ? rec.press_step / rec.control_rate_hz : -1.0;
    return data::ProducedEpisode{std::move(rec), [time_to_press_s, full](data::h5::Group& group) {
                                   group.set_attr("time_to_press_s", time_to_press_s);
                                   group.set_attr("images", std::string(full ? "full" : "mean_1x1"));
                                 }};
  };
  data::produce_episodes(store.get(), data::EpisodeKind::Rollouts, run, workers, produce, [&](int64_t, bool success) {
    ++done;
    done_successes += success ? 1 : 0;
    bar.set_status("SR " + std::to_string(done_successes) + "/" + std::to_string(done) + " " +
                   std::to_string((100 * done_successes + done / 2) / done) + "%");
    bar.advance();
  });
  throw_if_stop_requested("evaluate", "with " + std::to_string(run.resumed + done) + " of " +
                                          std::to_string(opt.rollouts) + " rollouts done",
                          "they are kept in " + data::EpisodeStore::parts_dir(opt.out) + ": rerun with --resume to continue");

  if (!store) return summary;  // rank 0 alone writes the file
  data::DatasetInfo info;
  info.env_json = env;
  store->assemble(
      info, count,
      [&](data::h5::File& file, const data::DatasetInfo& full, const std::vector<std::string>& names) {
        conclude();
        data::finish_dataset(file, full, names, {});
        write_evaluation_attrs(file.open_group("data"), opt, successes, summary);
      });
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  bar.finish(format_summary(opt.policy_name, summary) + " -> " + opt.out);
  return summary;
}

EvaluationSummary evaluate_expert(EvaluateOptions options) {
  options.policy_name = "expert";
  options.strategy = "expert";
  const sim::ExpertConfig expert = options.expert;
  return evaluate_policy(options, [expert](cell::Cell& cell, int) -> std::unique_ptr<cell::Policy> {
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
