#pragma once
// Training of a DiffusionPolicy on an ipress demos file (datasets/SCHEMA.md), as Diffusion
// Policy's train_diffusion_unet_hybrid_workspace:
//   windows: SequenceSampler over /mask/train episodes (all episodes if the mask is empty), with
//     TrainOptions::pad_after (DP's Ta - 1 by default);
//     obs = first To steps (wrist_rgb in [0,1], low-dim per strategy), actions = all T steps;
//   normalisers fitted on all training actions / low-dim rows and stored in the policy;
//   AdamW lr 1e-4, betas (0.95, 0.999), eps 1e-8, weight decay 1e-6 over all parameters;
//   random crop + colour jitter (TrainOptions::color_jitter, per image) in training only;
//   cosine schedule with min(500, steps) warm-up steps, stepped per batch; EMA (optim/ema.h,
//   DP's constants) after every step, the EMA weights are what is saved and evaluated;
//   validation loss (EMA model, eval mode, fixed seed) on /mask/valid windows every val_every steps.
// Outputs: <out> (EMA policy checkpoint; metadata adds strategy, preset, horizons, crop, AST hash
//   through the config; written only once the last step is done), <out>.train.safetensors (raw
//   weights + AdamW state + step, for --resume; written last at every checkpoint, it names the file
//   with the EMA weights of its step), <out>.ema-a / .ema-b.safetensors (the EMA weights of an
//   unfinished run, the two slots written in turn at each checkpoint_every and at stop_after, so a
//   kill while one is written leaves the other, which the train state names; removed when <out>
//   is written), <out>.log.jsonl (one {"step","loss","lr"[,"val_loss"]} object per logged step),
//   <out>.loss.svg (training and validation loss curves). All written via temporary names.
// Same seed and thread count -> same weights. Errors (missing file, strategy needing features
// without a FeatureSource, too-short episodes) are ipress::Error with a clear message.
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/base/option_table.h"
#include "ipress/base/progress.h"
#include "ipress/diffusion/policy.h"

namespace ipress::diffusion {

struct TrainOptions {
  std::string data_path;
  std::string out_path;
  Strategy strategy = Strategy::VisionOnly;
  std::string preset = "quick";
  int64_t steps = 1000;
  int64_t batch_size = 64;
  int threads = 0;  // <= 0: all cores
  bool resume = false;
  uint64_t seed = 42;
  double lr = 1e-4;
  int64_t warmup_steps = 500;  // capped at steps
  int64_t val_every = 0;       // 0: only at the end
  int64_t log_every = 10;
  int64_t checkpoint_every = 0;  // 0: only at the end
  int64_t stop_after = 0;  // > 0: save and return once this many steps are done (resume later)
  const FeatureSource* features = nullptr;  // needed by the AST strategies
  std::string feature_hint = "--ast CKPT";  // how the CLI names the missing feature source
  /// The AST checkpoint and its feature cache as files (`train-policy --ast`, `--features`), for
  /// train_policy_with_ast, which binds them into features and ast_* below ("" cache: the default).
  std::string ast_checkpoint, feature_cache;
  /// The policy's AST (diffusion/ast_features.h AstBinding): its hash goes into the config's
  /// feature_hash (when `features` is null, e.g. soft-sensor's click detector), path and task into
  /// the checkpoint metadata (ast_path, ast_task, ast_hash).
  std::string ast_path, ast_hash, ast_task;
  /// Overrides of the preset (tests, small machines): encoder "tiny" and smaller U-Nets.
  std::string encoder;               // "" keeps the preset's (resnet18)
  std::vector<int64_t> down_dims;    // empty keeps the preset's
  int64_t step_embed_dim = 0;        // 0 keeps 128
  /// Crop side as a fraction of the image (random in training, centre at evaluation); 0 keeps the
  /// preset's 0.9; 1 = no crop (no shift augmentation). Rounded down to even sizes.
  double crop_fraction = 0;
  /// SpatialSoftmax temperature of the image encoder (PolicyConfig::keypoint_temperature); 0 keeps 1.
  double keypoint_temperature = 0;
  /// Steps past an episode's end a training window may reach (diffusion/sampler.h, replicate
  /// padding); < 0 keeps Diffusion Policy's Ta - 1, which with Ta = 1 never shows the policy the
  /// last T - To steps of a demonstration as an observation. T - To (14) covers every step.
  int64_t pad_after = -1;
  /// PolicyConfig::low_dim_embed: > 0 passes the strategy's low-dim input through a learned
  /// Linear to this width; 0 concatenates it as is.
  int64_t low_dim_embed = 0;
  /// PolicyConfig::ast_pooling: which AST vector an embedding strategy reads (the features source
  /// must be of the same pooling: bind_ast). Cls for every other strategy.
  nn::AstPooling ast_pooling = nn::AstPooling::Cls;
  /// Training augmentation after the random crop: vision::policy_color_jitter() per image, or none.
  bool color_jitter = true;
  ProgressBar::Mode progress = ProgressBar::Mode::Auto;
};

struct TrainResult {
  int64_t steps_done = 0;
  double first_loss = 0, last_loss = 0;  // means over the first / last log_every steps
  double val_loss = -1;                  // last validation loss (-1 without valid episodes)
};

/// In-memory demonstrations for training (all frames decoded once).
struct DemoSet {
  int64_t height = 0, width = 0, low_dim = 0, action_dim = 3;
  std::vector<std::string> names;
  std::vector<int64_t> lengths;
  std::vector<std::vector<uint8_t>> frames;  // per episode (T,H,W,3)
  std::vector<std::vector<float>> actions;   // per episode (T,action_dim)
  std::vector<std::vector<float>> low;       // per episode (T,low_dim)
};

/// Loads the named episodes with the low-dim inputs of `strategy` (button state for oracle and
/// soft-sensor, features from `features` for the AST strategies).
DemoSet load_demos(const std::string& path, const std::vector<std::string>& episodes, Strategy strategy,
                   const FeatureSource* features, const std::string& feature_hint = "--ast CKPT");

/// Batch of the given windows (raw values; PolicyBatch layout).
PolicyBatch make_batch(const DemoSet& demos, const SequenceSampler& sampler, const std::vector<size_t>& windows);

TrainResult train_policy(const TrainOptions& options);

/// What `ipress train-policy` and the pipeline run: options.ast_checkpoint bound for the strategy
/// (bind_ast: its task checked, its feature cache at options.feature_cache built or reused), then
/// train_policy. A strategy that hears no AST ignores a given one, saying so on stderr.
TrainResult train_policy_with_ast(TrainOptions options);

/// The rows of TrainOptions (base/option_table.h): `ipress train-policy`'s flags, the pipeline's
/// settings ("train_policy" in run.json and stage records) and its child processes' arguments.
const OptionTable<TrainOptions>& train_options();

}  // namespace ipress::diffusion
