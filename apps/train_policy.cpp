// ipress train-policy: train a Diffusion Policy on demos.h5 with an integration strategy
// (diffusion/train.h; its flags are diffusion::train_options()).
#include <cstdio>
#include <thread>

#include "commands.h"
#include "ipress/diffusion/train.h"
#include "option_cli.h"

namespace ipress::apps {

void add_train_policy_command(CLI::App& app) {
  auto opt = std::make_shared<diffusion::TrainOptions>();
  opt->threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  CLI::App* sub = app.add_subcommand("train-policy", "train a Diffusion Policy with an integration strategy");
  const auto print = add_table_options(sub, opt, diffusion::train_options());
  sub->callback([opt, print]() {
    if (*print) return print_options(*opt, diffusion::train_options());
    const diffusion::TrainResult r = diffusion::train_policy_with_ast(*opt);
    std::printf("train-policy: %lld steps, loss %.4g -> %.4g%s, wrote %s\n", static_cast<long long>(r.steps_done),
                r.first_loss, r.last_loss, r.val_loss >= 0 ? (", val " + std::to_string(r.val_loss)).c_str() : "",
                opt->out_path.c_str());
  });
}

}  // namespace ipress::apps
