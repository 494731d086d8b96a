// ipress collect: expert demonstrations in the simulated cell -> demos.h5 (runs/collect.h).
#include <cstdio>
#include <regex>
#include <thread>

#include "commands.h"
#include "ipress/base/error.h"
#include "ipress/runs/collect.h"

namespace ipress::apps {

void add_collect_command(CLI::App& app) {
  auto opt = std::make_shared<runs::CollectOptions>();
  auto image_size = std::make_shared<std::string>("240x320");
  opt->threads = std::max(1u, std::thread::hardware_concurrency());
  CLI::App* sub = app.add_subcommand("collect", "gather expert demonstrations in the simulated cell -> demos.h5");
  sub->add_option("--episodes", opt->episodes, "number of demonstrations")->required();
  sub->add_option("--out", opt->out, "output dataset (HDF5, layout in datasets/SCHEMA.md)")->required();
  sub->add_option("--seed", opt->seed, "run seed (episode i uses a seed derived from it and i)")->capture_default_str();
  sub->add_option("--button", opt->button_type, "button type (datasets/buttons/<TYPE>.json)")->capture_default_str();
  sub->add_option("--image-size", *image_size, "wrist camera size HxW")->capture_default_str();
  sub->add_option("--threads", opt->threads, "episodes simulated in parallel")->capture_default_str();
  sub->add_option("--valid-fraction", opt->valid_fraction, "share of episodes in /mask/valid")->capture_default_str();
  sub->add_flag("--resume", opt->resume, "continue an interrupted run from <out>.parts");
  sub->add_flag("--overwrite", opt->overwrite, "replace an existing output (and stale parts)");
  sub->callback([opt, image_size]() {
    std::smatch m;
    if (!std::regex_match(*image_size, m, std::regex(R"((\d+)x(\d+))")))
      throw Error("collect: --image-size must look like 240x320 (height x width), got '" + *image_size + "'");
    opt->image_height = std::stoi(m[1]);
    opt->image_width = std::stoi(m[2]);
    runs::collect(*opt);
  });
}

}  // namespace ipress::apps
