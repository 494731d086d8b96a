#pragma once
// `ipress collect`: expert demonstrations of the simulated cell into one dataset file
// (data/dataset.h layout), episodes in parallel threads, crash-safe and resumable.
//
// Episode i gets the seed episode_seed(run seed, i), so the data do not depend on the thread count.
// Every finished episode is written to <out>.parts/demo_<i>.h5 (temporary name, then rename);
// at the end the parts are merged in episode order into <out>.tmp, the masks are written, <out>.tmp
// is renamed to <out> and the parts are deleted. Killing the process at any moment therefore leaves
// either no file at <out> or a complete one, and <out>.parts holds only complete episodes, which
// --resume reuses (the parts remember the run's settings; resuming with other settings is an error).
#include <cstdint>
#include <functional>
#include <string>

#include "ipress/base/option_table.h"
#include "ipress/data/episode.h"
#include "ipress/sim/cell_config.h"
#include "ipress/sim/expert.h"

namespace ipress::runs {

struct CollectOptions {
  int64_t episodes = 0;
  std::string out;                      // final dataset path
  uint64_t seed = 0;
  std::string button_type = "tactile_12mm";
  int image_height = 240, image_width = 320;
  int threads = 1;
  double valid_fraction = 0.1;
  bool resume = false;
  bool overwrite = false;
  bool progress = true;                 // progress bar on a terminal, one summary line otherwise
  std::string cell;                     // "" = the simulated cell; "ur://HOST" = the real one (runs/real_cell_runs.h)
  std::string cell_config;              // the real cell's JSON (with cell)
};

/// The rows of CollectOptions (base/option_table.h): `ipress collect`'s flags and the pipeline's
/// "collect" settings.
const OptionTable<CollectOptions>& collect_options();

struct CollectSummary {
  int64_t episodes = 0, resumed = 0, successes = 0, steps = 0;
  double seconds = 0;
};

/// The seed of episode `index` of a run.
uint64_t episode_seed(uint64_t run_seed, int64_t index);

/// Produces one episode for (episode seed, index); called concurrently from `threads` threads, each
/// with its own worker id in [0, threads) (so that a worker can own a simulator instance).
using EpisodeSource = std::function<data::EpisodeRecord(uint64_t seed, int64_t index, int worker)>;

/// The collection driver with an arbitrary episode source (tests use synthetic episodes).
/// env_json: all parameters of the source, stored as /data attr env and compared on --resume.
/// Errors (ipress::Error, nothing left at <out>): episodes < 1, threads < 1, bad valid fraction,
/// unwritable output location, existing <out> without overwrite, existing parts without --resume
/// or --overwrite, parts of a run with other settings, or the first exception of the source.
CollectSummary collect_episodes(const CollectOptions& options, const EpisodeSource& source, const std::string& env_json);

/// The /data attr `env` of datasets made in the simulated cell: every cell and expert parameter as
/// JSON. `collect` and `evaluate` both write it, so `wasserstein-report` can compare the two.
std::string collection_env_json(const sim::CellConfig& cell, const sim::ExpertConfig& expert);

/// `ipress collect`: the automated expert (sim/expert.h) in the simulated cell (sim/sim_cell.h),
/// one SimCell per thread. Unknown button types and bad sizes are rejected before any work.
CollectSummary collect(const CollectOptions& options);

}  // namespace ipress::runs
