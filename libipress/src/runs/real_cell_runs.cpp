#include "ipress/runs/real_cell_runs.h"

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/cell/rollout.h"
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "ipress/base/atomic_file.h"
#include "ipress/base/dist.h"
#ifdef IPRESS_HAVE_REAL_CELL
#include "ipress/real/cell_tools.h"
#include "ipress/real/real_cell.h"
#endif

namespace ipress::runs {

#ifdef IPRESS_HAVE_REAL_CELL

bool real_cell_built() { return true; }

RealCellStage prepare_real_cell(const std::string& url, const std::string& config_path, const std::string& stage,
                                sim::ExpertConfig expert, int image_height, int image_width) {
  if (dist::active())
    throw Error(stage + ": --cell: the real cell is one robot; run this stage as one process, without an MPI launcher "
                "(this job has " + std::to_string(dist::size()) + " ranks)");
  if (config_path.empty())
    throw Error(stage + ": --cell needs --cell-config FILE (the real cell's JSON; `ipress cell-teach` writes it)");
  real::RealCellConfig cfg = real::load_real_cell_config(config_path);
  real::apply_cell_url(url, cfg);
  cfg.camera.out_height = image_height;
  cfg.camera.out_width = image_width;
  real::validate_real_cell_config(cfg, config_path);
  expert.start_half_xy_m = cfg.start_half_xy_m;
  expert.start_min_height_m = cfg.start_min_height_m;
  expert.start_max_height_m = cfg.start_max_height_m;
  sim::validate_expert_config(expert);
  RealCellStage s;
  s.expert = expert;
  s.button_type = cfg.button_type;
  s.env_json = real::real_cell_env_json(cfg, sim::expert_config_json(expert));
  s.connect = [cfg](int h, int w) -> std::unique_ptr<cell::Cell> {
    real::RealCellConfig c = cfg;
    c.camera.out_height = h;
    c.camera.out_width = w;
    return std::make_unique<real::RealCell>(c);
  };
  return s;
}

namespace {

real::RealCellConfig tool_config(const CellToolOptions& o, const std::string& tool) {
  real::RealCellConfig c;
  if (!o.cell_config.empty()) c = real::load_real_cell_config(o.cell_config);
  else if (tool == "cell-check") throw Error("cell-check: --cell-config FILE is required (the devices to check)");
  if (!o.cell.empty()) real::apply_cell_url(o.cell, c);
  return c;
}

}  // namespace

bool cell_check(const CellToolOptions& o) {
  if (!(o.listen_s > 0 && o.listen_s <= 60)) throw Error("cell-check: --listen must be in (0, 60] s");
  return real::check_cell(tool_config(o, "cell-check"), stdout, o.listen_s);
}

void cell_teach(const CellToolOptions& o) {
  if (o.out.empty()) throw Error("cell-teach: --out FILE is required");
  std::error_code ec;
  if (std::filesystem::exists(o.out, ec) && !o.overwrite)
    throw Error("cell-teach: " + o.out + " exists (pass --overwrite to replace it)");
  if (o.cell.empty() && o.cell_config.empty()) throw Error("cell-teach: give --cell ur://HOST (and/or --cell-config FILE)");
  const real::RealCellConfig taught = real::teach_cell(tool_config(o, "cell-teach"), [] {
    std::string line;
    if (!std::getline(std::cin, line)) throw Error("cell-teach: stdin closed before the operator confirmed");
  }, stdout);
  write_text_atomic(o.out, real::real_cell_config_json(taught) + "\n");
  std::printf("cell-teach: wrote %s\n", o.out.c_str());
}

#else

bool real_cell_built() { return false; }

bool cell_check(const CellToolOptions&) {
  throw Error("cell-check: this ipress was built without the real cell (IPRESS_REAL_CELL=OFF: install libasound2-dev and reconfigure)");
}
void cell_teach(const CellToolOptions&) {
  throw Error("cell-teach: this ipress was built without the real cell (IPRESS_REAL_CELL=OFF: install libasound2-dev and reconfigure)");
}

RealCellStage prepare_real_cell(const std::string&, const std::string&, const std::string& stage, sim::ExpertConfig,
                                int, int) {
  throw Error(stage + ": --cell: this ipress was built without the real cell (IPRESS_REAL_CELL=OFF: install "
              "libasound2-dev, scripts/install-deps.sh, and reconfigure)");
}

#endif

const OptionTable<CellToolOptions>& cell_tool_options() {
  static const OptionTable<CellToolOptions> table = [] {
    using T = CellToolOptions;
    OptionTable<T> t("cell");
    t.add("cell", "--cell", &T::cell, "the robot at ur://HOST[:PORT] (replaces the config file's host)").run();
    t.add("cell_config", "--cell-config", &T::cell_config, "the real cell's config (JSON; cell-teach writes one)").run();
    t.add("out", "--out", &T::out, "cell-teach: the taught config to write").run();
    t.add("listen_s", "--listen", &T::listen_s, "cell-check: seconds to watch the camera, microphone and button").run();
    t.add_switch("overwrite", "--overwrite", &T::overwrite, true, "cell-teach: replace an existing --out").run();
    return t;
  }();
  return table;
}

CollectSummary collect_real_cell(const CollectOptions& options) {
  const RealCellStage stage =
      prepare_real_cell(options.cell, options.cell_config, "collect", sim::ExpertConfig(), options.image_height, options.image_width);
  CollectOptions o = options;
  o.threads = 1;  // one robot
  std::unique_ptr<cell::Cell> cell;
  const EpisodeSource source = [&](uint64_t seed, int64_t, int) {
    if (!cell) cell = stage.connect(options.image_height, options.image_width);
    Generator g = Generator::derive(seed, 200);  // as sim::run_expert_episode draws its start
    const auto start = sim::sample_start_pos(stage.expert, cell->button_top_pos(), g);
    sim::ExpertPolicy policy(stage.expert, cell->button_top_pos(), cell->control_rate_hz());
    return cell::run_episode(*cell, policy, start, seed, stage.expert.rollout, stage.button_type);
  };
  return collect_episodes(o, source, stage.env_json);
}

}  // namespace ipress::runs
