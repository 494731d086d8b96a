// ipress cell-check and ipress cell-teach: the real cell's setup tools (runs/real_cell_runs.h;
// their flags are runs::cell_tool_options()).
#include <cstdlib>

#include "commands.h"
#include "ipress/runs/real_cell_runs.h"
#include "option_cli.h"

namespace ipress::apps {

void add_cell_commands(CLI::App& app) {
  auto check = std::make_shared<runs::CellToolOptions>();
  CLI::App* c = app.add_subcommand(
      "cell-check", "connect to the real cell's arm, camera, microphone and button and print what each sees (nothing moves)");
  const auto print_c = add_table_options(c, check, runs::cell_tool_options());
  c->callback([check, print_c]() {
    if (*print_c) return print_options(*check, runs::cell_tool_options());
    if (!runs::cell_check(*check)) {
      std::fflush(stdout);
      std::_Exit(1);
    }
  });
  auto teach = std::make_shared<runs::CellToolOptions>();
  CLI::App* t = app.add_subcommand(
      "cell-teach", "record the real cell's button pose (fingertip on the cap, freedrive) and start box -> cell.json");
  const auto print_t = add_table_options(t, teach, runs::cell_tool_options());
  t->callback([teach, print_t]() {
    if (*print_t) return print_options(*teach, runs::cell_tool_options());
    runs::cell_teach(*teach);
  });
}

}  // namespace ipress::apps
