#include "ipress/runs/collect.h"

#include <atomic>
#include <chrono>
#include <memory>
#include <nlohmann/json.hpp>

#include "ipress/base/dist.h"
#include "ipress/base/interrupt.h"
#include "ipress/base/error.h"
#include "ipress/base/progress.h"
#include "ipress/base/rng.h"
#include "ipress/base/worker_pool.h"
#include "ipress/data/dataset.h"
#include "ipress/data/episode_store.h"
#include "ipress/sim/button.h"
#include "ipress/sim/cell_config.h"
#include "ipress/sim/expert.h"
#include "ipress/sim/sim_cell.h"

namespace ipress::runs {

uint64_t episode_seed(uint64_t run_seed, int64_t index) {
  return Generator::derive(run_seed, static_cast<uint64_t>(index)).next_u64();
}

CollectSummary collect_episodes(const CollectOptions& opt, const EpisodeSource& source, const std::string& env_json) {
  const auto t0 = std::chrono::steady_clock::now();
  if (opt.episodes < 1) throw Error("collect: --episodes must be >= 1, got " + std::to_string(opt.episodes));
  if (opt.threads < 1) throw Error("collect: --threads must be >= 1, got " + std::to_string(opt.threads));
  if (!(opt.valid_fraction >= 0 && opt.valid_fraction < 1))
    throw Error("collect: --valid-fraction must be in [0, 1), got " + std::to_string(opt.valid_fraction));
  if (opt.out.empty()) throw Error("collect: --out is required");
  // The run's identity: resuming must not mix episodes of different settings.
  nlohmann::json identity;
  try {
    identity["env"] = nlohmann::json::parse(env_json);
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string("collect: env description is not JSON: ") + e.what());
  }
  identity["seed"] = opt.seed;
  identity["episodes"] = opt.episodes;
  identity["valid_fraction"] = opt.valid_fraction;
  identity["schema_version"] = data::kSchemaVersion;
  data::EpisodeStoreOptions so;
  so.out = opt.out;
  so.kind = data::EpisodeKind::Demos;
  so.episodes = opt.episodes;
  so.identity_json = identity.dump();
  so.resume = opt.resume;
  so.overwrite = opt.overwrite;
  so.what = "collect";
  // checks the output, takes its lock, reuses or clears the parts (under MPI: rank 0's)
  std::unique_ptr<data::EpisodeStore> store;
  if (dist::is_root()) store = std::make_unique<data::EpisodeStore>(so);
  const data::EpisodeRun run = data::share_episode_run(store.get());
  const int64_t resumed = run.resumed;
  CollectSummary summary;
  summary.episodes = opt.episodes;
  summary.resumed = resumed;
  auto count = [&](int64_t, const data::h5::Group& g) {
    summary.successes += g.attr_bool("success") ? 1 : 0;
    summary.steps += g.attr_int("num_samples");
  };
  if (run.complete) {
    if (!store) return summary;
    store->visit_existing(count);
    std::fprintf(stderr, "collect: %s is complete already (made with these settings): nothing to do\n", opt.out.c_str());
    return summary;
  }

  ProgressBar bar("collect", opt.episodes, "episodes", opt.progress ? ProgressBar::Mode::Auto : ProgressBar::Mode::Quiet);
  if (resumed > 0) bar.advance(resumed, false);

  std::atomic<int64_t> written{0};
  data::produce_episodes(
      store.get(), data::EpisodeKind::Demos, run, opt.threads,
      [&](int64_t i, int w) { return data::ProducedEpisode{source(episode_seed(opt.seed, i), i, w), {}}; },
      [&](int64_t, bool) {
        ++written;
        bar.advance();
      });
  throw_if_stop_requested("collect", "with " + std::to_string(resumed + written.load()) + " of " +
                                         std::to_string(opt.episodes) + " episodes done",
                          "they are kept in " + data::EpisodeStore::parts_dir(opt.out) + ": rerun with --resume to continue");

  if (!store) return summary;  // rank 0 alone writes the file
  // Merge in episode order into <out> (through <out>.tmp).
  data::DatasetInfo info;
  info.env_json = env_json;
  store->assemble(
      info, count,
      [&](data::h5::File& f, const data::DatasetInfo& full, const std::vector<std::string>& names) {
        std::vector<std::string> train, valid;
        data::split_train_valid(names, opt.valid_fraction, opt.seed, train, valid);
        data::finish_dataset(f, full, train, valid);
      });
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  char extra[256];
  std::snprintf(extra, sizeof extra, "%lld/%lld successful, %lld steps -> %s", static_cast<long long>(summary.successes),
                static_cast<long long>(summary.episodes), static_cast<long long>(summary.steps), opt.out.c_str());
  bar.finish(extra);
  return summary;
}

std::string collection_env_json(const sim::CellConfig& cell, const sim::ExpertConfig& expert) {
  nlohmann::json env;
  env["cell"] = nlohmann::json::parse(sim::cell_config_json(cell));
  // The expert's parameters as sim::expert_config_json writes them, with the rollout block reduced
  // to a flat time_limit_s (the env layout of schema version 1).
  nlohmann::json expert_json = nlohmann::json::parse(sim::expert_config_json(expert));
  expert_json.erase("rollout");
  expert_json["time_limit_s"] = expert.rollout.time_limit_s;
  env["expert"] = std::move(expert_json);
  return env.dump();
}

CollectSummary collect(const CollectOptions& options) {
  sim::CellConfig cell;
  cell.button_type = options.button_type;
  cell.image_height = options.image_height;
  cell.image_width = options.image_width;
  if (options.image_height < 16 || options.image_width < 16 || options.image_height > 4096 || options.image_width > 4096)
    throw Error("collect: --image-size must be between 16x16 and 4096x4096, got " + std::to_string(options.image_height) +
                "x" + std::to_string(options.image_width));
  sim::load_button_type(options.button_type);  // unknown type -> error listing the known ones
  sim::validate_cell_config(cell);
  const sim::ExpertConfig expert;
  sim::validate_expert_config(expert);


  // One cell per worker thread, created on first use (each owns its GL context).
  std::vector<std::unique_ptr<sim::SimCell>> cells(static_cast<size_t>(std::max(1, options.threads)));
  const EpisodeSource source = [&](uint64_t seed, int64_t, int worker) {
    auto& c = cells[static_cast<size_t>(worker)];
    if (!c) c = std::make_unique<sim::SimCell>(cell);
    return sim::run_expert_episode(*c, expert, seed);
  };
  return collect_episodes(options, source, collection_env_json(cell, expert));
}

}  // namespace ipress::runs
