#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "commands.h"

namespace ipress::apps {
namespace {

struct PlannedCommand {
  const char* name;
  const char* summary;
  const char* issue;
};

// Remove a line here when the command gets its own apps/<name>.cpp.
const std::vector<PlannedCommand> kPlanned = {};

}  // namespace

void add_not_built_commands(CLI::App& app) {
  for (const PlannedCommand& c : kPlanned) {
    CLI::App* sub = app.add_subcommand(c.name, std::string(c.summary) + " [not built yet]");
    sub->allow_extras();
    const std::string name = c.name, issue = c.issue;
    sub->callback([name, issue]() {
      std::fprintf(stderr, "ipress %s: not built yet (tracked in issue %s)\n", name.c_str(), issue.c_str());
      std::exit(2);
    });
  }
}

}  // namespace ipress::apps
