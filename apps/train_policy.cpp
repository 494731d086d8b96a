// ipress train-policy: train a Diffusion Policy on demos.h5 with an integration strategy
// (diffusion/train.h).
#include <cstdio>
#include <thread>

#include "commands.h"
#include "ipress/base/error.h"
#include "ipress/diffusion/ast_features.h"
#include "ipress/diffusion/train.h"

namespace ipress::apps {

void add_train_policy_command(CLI::App& app) {
  auto opt = std::make_shared<diffusion::TrainOptions>();
  auto strategy = std::make_shared<std::string>();
  auto ast = std::make_shared<std::string>();
  auto features = std::make_shared<std::string>();
  auto pooling = std::make_shared<std::string>("cls");
  opt->threads = int(std::max(1u, std::thread::hardware_concurrency()));
  CLI::App* sub = app.add_subcommand("train-policy", "train a Diffusion Policy with an integration strategy");
  sub->add_option("--data", opt->data_path, "demonstrations (HDF5 from collect)")->required();
  sub->add_option("--strategy", *strategy,
                  "vision-only | oracle | soft-sensor | deep-fusion-logits | deep-fusion-embedding | generic-embedding")
      ->required();
  sub->add_option("--ast", *ast,
                  "AST checkpoint: the generic AST (pretrain-ast) for generic-embedding, the click detector "
                  "(finetune-ast) for deep-fusion-* and soft-sensor");
  sub->add_option("--features", *features,
                  "feature cache of --ast on --data (built or reused; default <out dir>/<data>.<ast>.features.h5)");
  sub->add_option("--out", opt->out_path, "policy checkpoint (safetensors; EMA weights)")->required();
  sub->add_option("--preset", opt->preset, "quick (U-Net 64-128-256, DDIM 8) | paper (256-512-1024, DDIM 16)")
      ->capture_default_str();
  sub->add_option("--steps", opt->steps, "optimiser steps")->capture_default_str();
  sub->add_option("--batch", opt->batch_size, "batch size")->capture_default_str();
  sub->add_option("--lr", opt->lr, "peak learning rate (AdamW, cosine schedule)")->capture_default_str();
  sub->add_option("--warmup-steps", opt->warmup_steps, "linear warm-up steps (capped at --steps)")
      ->capture_default_str();
  sub->add_option("--threads", opt->threads, "threads")->capture_default_str();
  sub->add_option("--seed", opt->seed, "seed")->capture_default_str();
  sub->add_option("--val-every", opt->val_every, "validation loss every N steps (0: at the end)")->capture_default_str();
  sub->add_option("--checkpoint-every", opt->checkpoint_every, "checkpoint every N steps (0: at the end)")
      ->capture_default_str();
  sub->add_option("--encoder", opt->encoder, "override the image encoder (resnet18 | small | tiny)");
  sub->add_option("--crop-fraction", opt->crop_fraction,
                  "crop side / image side (random crop in training, centre crop at evaluation; 1 = no crop; 0: "
                  "the preset's 0.9)");
  sub->add_option("--keypoint-temperature", opt->keypoint_temperature,
                  "SpatialSoftmax temperature T of the image encoder, softmax(logits / T) (0: Diffusion Policy's 1; the "
                  "quick pipeline uses 0.1 with the small encoder)");
  sub->add_option("--pad-after", opt->pad_after,
                  "steps past a demonstration's end a training window may reach, replicate-padded (-1: Diffusion "
                  "Policy's Ta - 1 = 0; 14 = T - To makes every step an observation; the quick pipeline's)")
      ->capture_default_str();
  sub->add_option("--low-dim-embed", opt->low_dim_embed,
                  "width of a learned linear projection of the strategy's low-dim input (button state, AST logits "
                  "or embedding) per frame before it joins the image features (0: concatenated as is)")
      ->capture_default_str();
  sub->add_option("--ast-pooling", *pooling,
                  "the AST vector an embedding strategy reads per step: cls (AST's pooled output) | patch-max "
                  "(per channel, the maximum over the patch tokens; the quick pipeline's)")
      ->check(CLI::IsMember({"cls", "patch-max"}))
      ->capture_default_str();
  sub->add_option("--down-dims", opt->down_dims, "override the U-Net's channels per level, e.g. 32,64,128")
      ->delimiter(',');
  sub->add_flag("--resume", opt->resume, "continue from <out>.train.safetensors");
  sub->add_flag_callback("--no-color-jitter", [opt]() { opt->color_jitter = {}; },
                         "train without colour jitter (default: brightness 0.3, contrast 0.4, saturation 0.5, hue "
                         "0.08, sharpness 0.5)");
  sub->callback([opt, strategy, ast, features, pooling]() {
    opt->strategy = diffusion::parse_strategy(*strategy);
    opt->ast_pooling = nn::parse_ast_pooling(*pooling);
    if (diffusion::required_ast_task(opt->strategy).empty() && !ast->empty())
      std::fprintf(stderr, "train-policy: strategy %s uses no AST; --ast %s ignored\n", strategy->c_str(), ast->c_str());
    const diffusion::AstBinding bind =
        diffusion::bind_ast(opt->strategy, *ast, opt->data_path, opt->out_path, *features, opt->threads,
                            /*quiet=*/false, opt->ast_pooling);
    opt->features = bind.features.get();
    opt->ast_path = bind.path;
    opt->ast_hash = bind.hash;
    opt->ast_task = bind.task;
    const auto r = diffusion::train_policy(*opt);
    std::printf("train-policy: %lld steps, loss %.4g -> %.4g%s, wrote %s\n", (long long)r.steps_done, r.first_loss,
                r.last_loss, r.val_loss >= 0 ? (", val " + std::to_string(r.val_loss)).c_str() : "",
                opt->out_path.c_str());
  });
}

}  // namespace ipress::apps
