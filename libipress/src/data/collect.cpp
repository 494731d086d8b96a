#include "ipress/data/collect.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <exception>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "ipress/core/error.h"
#include "ipress/core/output_lock.h"
#include "ipress/core/text_file.h"
#include "ipress/core/progress.h"
#include "ipress/core/rng.h"
#include "ipress/data/dataset.h"
#include "ipress/sim/button.h"
#include "ipress/sim/cell_config.h"
#include "ipress/sim/expert.h"
#include "ipress/sim/sim_cell.h"

namespace fs = std::filesystem;

namespace ipress::data {
namespace {

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A complete part holds the episode group; a part that does not open is redone.
bool part_is_complete(const fs::path& part, const std::string& name) {
  try {
    h5::File f = h5::File::open(part.string());
    return f.is_group(name) && f.open_group(name).has_attr("num_samples");
  } catch (const Error&) {
    return false;
  }
}

void check_output_location(const fs::path& out) {
  fs::path dir = out.parent_path();
  if (dir.empty()) dir = ".";
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw Error(out.string() + ": output directory " + dir.string() + " does not exist");
  if (::access(dir.c_str(), W_OK) != 0) throw Error(out.string() + ": output directory " + dir.string() + " is not writable");
}

}  // namespace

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
  const fs::path out(opt.out);
  const fs::path parts(opt.out + ".parts");
  const fs::path tmp(opt.out + ".tmp");
  std::error_code ec;
  if (fs::exists(out, ec) && !opt.overwrite)
    throw Error(opt.out + ": already exists (pass --overwrite to replace it)");
  check_output_location(out);
  const OutputLock lock(opt.out, "collect");  // one writer per output

  // The run's identity: resuming must not mix episodes of different settings.
  nlohmann::json run;
  try {
    run["env"] = nlohmann::json::parse(env_json);
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string("collect: env description is not JSON: ") + e.what());
  }
  run["seed"] = opt.seed;
  run["episodes"] = opt.episodes;
  run["valid_fraction"] = opt.valid_fraction;
  run["schema_version"] = kSchemaVersion;
  const std::string run_text = run.dump(2);
  const fs::path run_file = parts / "run.json";

  if (fs::exists(parts, ec)) {
    if (opt.resume) {
      if (!fs::exists(run_file, ec) || read_text(run_file) != run_text)
        throw Error(parts.string() + ": these parts belong to a run with other settings (seed, episodes, button, "
                                     "image size, ...); resume with the same settings or pass --overwrite");
    } else if (opt.overwrite) {
      fs::remove_all(parts, ec);
      if (ec) throw Error(parts.string() + ": cannot remove: " + ec.message());
    } else {
      throw Error(parts.string() + ": parts of an interrupted run exist; pass --resume to continue it or "
                                   "--overwrite to start over");
    }
  }
  if (!fs::exists(parts, ec)) {
    fs::create_directories(parts, ec);
    if (ec) throw Error(parts.string() + ": cannot create: " + ec.message());
    write_text_atomic(run_file, run_text);
  }
  // leftovers of episodes that were being written when the last run died
  for (const auto& entry : fs::directory_iterator(parts))
    if (entry.path().extension() == ".tmp") fs::remove(entry.path(), ec);

  std::vector<int64_t> todo;
  int64_t resumed = 0;
  auto part_path = [&](int64_t i) { return parts / (episode_name(EpisodeKind::Demos, i) + ".h5"); };
  for (int64_t i = 0; i < opt.episodes; ++i) {
    if (opt.resume && part_is_complete(part_path(i), episode_name(EpisodeKind::Demos, i)))
      ++resumed;
    else
      todo.push_back(i);
  }

  ProgressBar bar("collect", opt.episodes, "episodes", opt.progress ? ProgressBar::Mode::Auto : ProgressBar::Mode::Quiet);
  if (resumed > 0) bar.advance(resumed, false);

  std::atomic<size_t> next{0};
  std::atomic<bool> failed{false};
  std::exception_ptr error;
  std::mutex error_mu;
  auto worker = [&](int w) {
    while (!failed.load()) {
      const size_t k = next.fetch_add(1);
      if (k >= todo.size()) return;
      const int64_t i = todo[k];
      try {
        const sim::EpisodeRecord rec = source(episode_seed(opt.seed, i), i, w);
        const fs::path part = part_path(i);
        const fs::path part_tmp = part.string() + ".tmp";
        {
          h5::File f = h5::File::create(part_tmp.string());
          write_episode(f, episode_name(EpisodeKind::Demos, i), rec);
          f.close();
        }
        fs::rename(part_tmp, part);
        bar.advance();
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mu);
        if (!error) error = std::current_exception();
        failed = true;
      }
    }
  };
  const int n_threads = static_cast<int>(std::min<size_t>(static_cast<size_t>(opt.threads), std::max<size_t>(todo.size(), 1)));
  if (n_threads <= 1) {
    worker(0);
  } else {
    std::vector<std::thread> pool;
    for (int w = 0; w < n_threads; ++w) pool.emplace_back(worker, w);
    for (auto& t : pool) t.join();
  }
  if (error) std::rethrow_exception(error);

  // Merge in episode order into <out>.tmp, then rename into place.
  CollectSummary summary;
  summary.episodes = opt.episodes;
  summary.resumed = resumed;
  std::vector<std::string> names;
  DatasetInfo info;
  info.kind = EpisodeKind::Demos;
  info.env_json = env_json;
  {
    h5::File f = h5::File::create(tmp.string());
    h5::Group data = f.create_group("data");
    for (int64_t i = 0; i < opt.episodes; ++i) {
      const std::string name = episode_name(EpisodeKind::Demos, i);
      h5::File part = h5::File::open(part_path(i).string());
      data.copy_from(part, name, name);
      const h5::Group g = data.open_group(name);
      summary.successes += g.attr_bool("success") ? 1 : 0;
      summary.steps += g.attr_int("num_samples");
      if (i == 0) {
        info.control_rate_hz = g.attr_double("control_rate_hz");
        info.mic_rate_hz = g.open_dataset("audio/mic").attr_double("rate_hz");
        info.ft_rate_hz = g.open_dataset("ft/wrench").attr_double("rate_hz");
      }
      names.push_back(name);
    }
    std::vector<std::string> train, valid;
    split_train_valid(names, opt.valid_fraction, opt.seed, train, valid);
    finish_dataset(f, info, train, valid);
    f.close();
  }
  fs::rename(tmp, out, ec);
  if (ec) throw Error(opt.out + ": cannot rename " + tmp.string() + " into place: " + ec.message());
  fs::remove_all(parts, ec);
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

}  // namespace ipress::data
