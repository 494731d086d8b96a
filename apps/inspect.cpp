// ipress inspect: validate a dataset or evaluation file and print its summary (data/summary.h).
#include <cstdio>

#include "commands.h"
#include "ipress/data/summary.h"

namespace ipress::apps {

void add_inspect_command(CLI::App& app) {
  auto path = std::make_shared<std::string>();
  CLI::App* sub = app.add_subcommand("inspect", "summarise and validate a dataset or evaluation file");
  sub->add_option("file", *path, "ipress HDF5 file (demos or rollouts)")->required();
  sub->callback([path]() { std::fputs(data::format_summary(data::summarize_dataset(*path)).c_str(), stdout); });
}

}  // namespace ipress::apps
