// ipress evaluate: closed-loop rollouts of a policy (or the scripted expert) -> eval.h5 (eval/rollouts.h;
// its flags are eval::evaluate_options()).
#include <thread>

#include "commands.h"
#include "ipress/eval/rollouts.h"
#include "option_cli.h"

namespace ipress::apps {

void add_evaluate_command(CLI::App& app) {
  auto opt = std::make_shared<eval::EvaluateOptions>();
  opt->threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  CLI::App* sub = app.add_subcommand("evaluate", "closed-loop rollouts of a policy -> eval.h5");
  const auto print = add_table_options(sub, opt, eval::evaluate_options());
  sub->callback([opt, print]() {
    if (*print) return print_options(*opt, eval::evaluate_options());
    eval::evaluate(*opt);
  });
}

}  // namespace ipress::apps
