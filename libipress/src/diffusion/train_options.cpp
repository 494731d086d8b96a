// TrainOptions' rows (diffusion/train.h train_options) and train-policy with its AST given as files.
#include <cstdio>

#include "ipress/diffusion/ast_features.h"
#include "ipress/diffusion/train.h"

namespace ipress::diffusion {

TrainResult train_policy_with_ast(TrainOptions o) {
  if (required_ast_task(o.strategy).empty() && !o.ast_checkpoint.empty())
    std::fprintf(stderr, "train-policy: strategy %s uses no AST; --ast %s ignored\n", strategy_name(o.strategy).c_str(),
                 o.ast_checkpoint.c_str());
  const AstBinding bind = bind_ast(o.strategy, o.ast_checkpoint, o.data_path, o.out_path, o.feature_cache, o.threads,
                                   o.progress == ProgressBar::Mode::Quiet, o.ast_pooling);
  o.features = bind.features.get();
  o.ast_path = bind.path;
  o.ast_hash = bind.hash;
  o.ast_task = bind.task;
  return train_policy(o);
}

// The keys of the Setting rows are those of the pipeline's records since they began ("batch" for
// batch_size); rows added later are recorded only when set, so older records stay valid.
const OptionTable<TrainOptions>& train_options() {
  static const OptionTable<TrainOptions> table = [] {
    using T = TrainOptions;
    OptionTable<T> t("train-policy");
    t.add("data", "--data", &T::data_path, "demonstrations (HDF5 from collect)").run().required();
    t.add_enum("strategy", "--strategy", &T::strategy, strategy_name, parse_strategy,
               "STRATEGY",
               "integration strategy: vision-only | oracle | soft-sensor | deep-fusion-logits | deep-fusion-embedding | "
               "generic-embedding")
        .run()
        .required();
    t.add("ast", "--ast", &T::ast_checkpoint,
          "AST checkpoint: the generic AST (pretrain-ast) for generic-embedding, the click detector (finetune-ast) for "
          "deep-fusion-* and soft-sensor")
        .run();
    t.add("features", "--features", &T::feature_cache,
          "feature cache of --ast on --data (built or reused; default <out dir>/<data>.<ast>.features.h5)")
        .run();
    t.add("out", "--out", &T::out_path, "policy checkpoint (safetensors; EMA weights)").run().required();
    t.add("preset", "--preset", &T::preset, "quick (U-Net 64-128-256, DDIM 8) | paper (256-512-1024, DDIM 16)");
    t.add("steps", "--steps", &T::steps, "optimiser steps");
    t.add("batch", "--batch", &T::batch_size, "batch size");
    t.add("lr", "--lr", &T::lr, "peak learning rate (AdamW, cosine schedule)");
    t.add("warmup_steps", "--warmup-steps", &T::warmup_steps, "linear warm-up steps (capped at --steps)");
    t.add("threads", "--threads", &T::threads, "threads (<= 0: all cores)").run();
    t.add("seed", "--seed", &T::seed, "seed").run();
    t.add("val_every", "--val-every", &T::val_every, "validation loss every N steps (0: at the end)").run();
    t.add("log_every", "--log-every", &T::log_every, "a loss line in <out>.log.jsonl every N steps").run();
    t.add("checkpoint_every", "--checkpoint-every", &T::checkpoint_every, "checkpoint every N steps (0: at the end)")
        .run();
    t.add("stop_after", "--stop-after", &T::stop_after,
          "save and stop once this many steps are done (0: run to the end; --resume continues)")
        .run();
    t.add("encoder", "--encoder", &T::encoder, "override the image encoder (resnet18 | small | tiny; \"\": the preset's)");
    t.add("down_dims", "--down-dims", &T::down_dims, "override the U-Net's channels per level, e.g. 32,64,128");
    t.add("step_embed_dim", "--step-embed-dim", &T::step_embed_dim, "diffusion-step embedding width (0: 128)")
        .when_set();
    t.add("crop_fraction", "--crop-fraction", &T::crop_fraction,
          "crop side / image side (random crop in training, centre crop at evaluation; 1 = no crop; 0: the preset's "
          "0.9)");
    t.add("keypoint_temperature", "--keypoint-temperature", &T::keypoint_temperature,
          "SpatialSoftmax temperature T of the image encoder, softmax(logits / T) (0: Diffusion Policy's 1; the quick "
          "pipeline uses 0.1 with the small encoder)");
    t.add("pad_after", "--pad-after", &T::pad_after,
          "steps past a demonstration's end a training window may reach, replicate-padded (-1: Diffusion Policy's "
          "Ta - 1 = 0; 14 = T - To makes every step an observation)")
        .when_set();
    t.add("low_dim_embed", "--low-dim-embed", &T::low_dim_embed,
          "width of a learned linear projection of the strategy's low-dim input (button state, AST logits or "
          "embedding) per frame before it joins the image features (0: concatenated as is)")
        .when_set();
    t.add_enum("ast_pooling", "--ast-pooling", &T::ast_pooling, nn::ast_pooling_name, nn::parse_ast_pooling,
               "cls|patch-max",
               "the AST vector an embedding strategy reads per step: cls (AST's pooled output) | patch-max (per "
               "channel, the maximum over the patch tokens; the quick pipeline's)")
        .when_set();
    t.add_switch("color_jitter", "--no-color-jitter", &T::color_jitter, false,
                 "train without colour jitter (default: brightness 0.3, contrast 0.4, saturation 0.5, hue 0.08, "
                 "sharpness 0.5)")
        .when_set();
    t.add_switch("resume", "--resume", &T::resume, true, "continue from <out>.train.safetensors").run();
    return t;
  }();
  return table;
}

}  // namespace ipress::diffusion
