// ipress collect: expert demonstrations in the simulated cell -> demos.h5 (runs/collect.h; its
// flags are runs::collect_options()), or on the real cell with --cell (runs/real_cell_runs.h).
#include <thread>

#include "commands.h"
#include "ipress/runs/collect.h"
#include "ipress/runs/real_cell_runs.h"
#include "option_cli.h"

namespace ipress::apps {

void add_collect_command(CLI::App& app) {
  auto opt = std::make_shared<runs::CollectOptions>();
  opt->threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  CLI::App* sub = app.add_subcommand("collect", "gather expert demonstrations in the simulated cell (or the real one: --cell) -> demos.h5");
  const auto print = add_table_options(sub, opt, runs::collect_options());
  sub->callback([opt, print]() {
    if (*print) return print_options(*opt, runs::collect_options());
    if (opt->cell.empty()) runs::collect(*opt);
    else runs::collect_real_cell(*opt);
  });
}

}  // namespace ipress::apps
