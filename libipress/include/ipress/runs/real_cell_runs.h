#pragma once
// `collect` and `evaluate` on the real cell (real/real_cell.h): `--cell ur://HOST[:PORT]` with
// `--cell-config FILE` (the JSON `ipress cell-teach` writes; the URL's host and port replace the
// file's). The datasets keep the simulated cell's layout; their /data attr env is
// real::real_cell_env_json (kind "real_cell", no "cell" member), so no reader rebuilds a simulator
// from it and wasserstein-report compares real files only with real files.
// Without the real cell in the build (IPRESS_REAL_CELL=OFF) every function here throws
// ipress::Error saying so.
#include <functional>
#include <memory>
#include <string>

#include "ipress/base/option_table.h"
#include "ipress/cell/cell.h"
#include "ipress/runs/collect.h"
#include "ipress/sim/expert.h"

namespace ipress::runs {

/// What a stage needs of the real cell: its env attribute, the expert with the taught start box,
/// and a factory that connects to the cell with the dataset's image size.
struct RealCellStage {
  std::string env_json;
  sim::ExpertConfig expert;
  std::string button_type;
  std::function<std::unique_ptr<cell::Cell>(int image_height, int image_width)> connect;
};

/// Reads and checks the config (ipress::Error naming the file or the URL), nothing connected yet.
/// `expert` supplies the expert's other parameters (time limit, speeds); the start box is the
/// config's. image size: the dataset's, written into the env.
RealCellStage prepare_real_cell(const std::string& url, const std::string& config_path, const std::string& stage,
                                sim::ExpertConfig expert, int image_height, int image_width);

/// `ipress collect --cell URL --cell-config FILE`: the expert on the real cell, one episode at a
/// time (options.threads is ignored: one robot), crash-safe and resumable as collect.
CollectSummary collect_real_cell(const CollectOptions& options);

/// True if this build has the real cell.
bool real_cell_built();

/// `ipress cell-check` and `ipress cell-teach`.
struct CellToolOptions {
  std::string cell;         // ur://HOST[:PORT]; "" = the config file's host
  std::string cell_config;  // the real cell's JSON (cell-teach: optional, the devices to record with)
  std::string out;          // cell-teach: where the taught config is written
  double listen_s = 1.0;    // cell-check: how long to watch the camera, microphone and button
  bool overwrite = false;
};
const OptionTable<CellToolOptions>& cell_tool_options();

/// Connects to every device without moving the arm and prints what it sees (real/cell_tools.h);
/// false (after printing every device) if one failed.
bool cell_check(const CellToolOptions& options);
/// Records the button's pose and the start box (real/cell_tools.h teach_cell; the operator presses
/// Enter on stdin) and writes the taught config to options.out (atomically; an existing file
/// only with overwrite).
void cell_teach(const CellToolOptions& options);

}  // namespace ipress::runs
