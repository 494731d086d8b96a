// ipress train-policy: train a Diffusion Policy on demos.h5 with an integration strategy
// (diffusion/train.h).
#include <cstdio>
#include <thread>

#include "commands.h"
#include "ipress/core/error.h"
#include "ipress/diffusion/train.h"

namespace ipress::apps {

void add_train_policy_command(CLI::App& app) {
  auto opt = std::make_shared<diffusion::TrainOptions>();
  auto strategy = std::make_shared<std::string>();
  auto ast = std::make_shared<std::string>();
  opt->threads = int(std::max(1u, std::thread::hardware_concurrency()));
  CLI::App* sub = app.add_subcommand("train-policy", "train a Diffusion Policy with an integration strategy");
  sub->add_option("--data", opt->data_path, "demonstrations (HDF5 from collect)")->required();
  sub->add_option("--strategy", *strategy,
                  "vision-only | oracle | soft-sensor | deep-fusion-logits | deep-fusion-embedding | generic-embedding")
      ->required();
  sub->add_option("--ast", *ast, "AST checkpoint whose features the AST strategies use");
  sub->add_option("--out", opt->out_path, "policy checkpoint (safetensors; EMA weights)")->required();
  sub->add_option("--preset", opt->preset, "quick (U-Net 64-128-256, DDIM 8) | paper (256-512-1024, DDIM 16)")
      ->capture_default_str();
  sub->add_option("--steps", opt->steps, "optimiser steps")->capture_default_str();
  sub->add_option("--batch", opt->batch_size, "batch size")->capture_default_str();
  sub->add_option("--threads", opt->threads, "threads")->capture_default_str();
  sub->add_option("--seed", opt->seed, "seed")->capture_default_str();
  sub->add_option("--val-every", opt->val_every, "validation loss every N steps (0: at the end)")->capture_default_str();
  sub->add_option("--checkpoint-every", opt->checkpoint_every, "checkpoint every N steps (0: at the end)")
      ->capture_default_str();
  sub->add_option("--encoder", opt->encoder, "override the image encoder (resnet18 | tiny)");
  sub->add_flag("--resume", opt->resume, "continue from <out>.train.safetensors");
  sub->callback([opt, strategy, ast]() {
    opt->strategy = diffusion::parse_strategy(*strategy);
    if (diffusion::strategy_uses_features(opt->strategy)) {
      if (ast->empty()) throw Error("strategy " + *strategy + " needs --ast CKPT");
      throw Error("strategy " + *strategy + ": reading AST features from a cache (issue #5) is not integrated into "
                  "train-policy yet");
    }
    const auto r = diffusion::train_policy(*opt);
    std::printf("train-policy: %lld steps, loss %.4g -> %.4g%s, wrote %s\n", (long long)r.steps_done, r.first_loss,
                r.last_loss, r.val_loss >= 0 ? (", val " + std::to_string(r.val_loss)).c_str() : "",
                opt->out_path.c_str());
  });
}

}  // namespace ipress::apps
