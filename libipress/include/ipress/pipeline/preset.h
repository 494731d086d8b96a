#pragma once
// The sizes of one `ipress pipeline` run: every stage's settings in one struct, named presets.
//   micro  the integration test's: 4 demos at 24x32, ast-tiny a few steps, tiny image encoder,
//          a few policy steps, 2 rollouts of at most 8 s (the whole pipeline in about a minute).
//   quick  80 demos at 72x96, ast-tiny (time stride 6) 300 steps of multi-label mixtures,
//          finetune-ast's quick preset (lr 2e-4, foreign-sound mixing 0.3) for 16 epochs of 150
//          steps (the sweep's weaker detector: 8), the quick policy preset
//          (U-Net 64-128-256, DDIM 8) with the small image encoder at keypoint temperature 0.1
//          and the low-dim input through a learned projection to 32, the embedding strategies
//          reading the AST's patch tokens max-pooled, 1500 steps of batch 32 at lr
//          1e-3, 40 rollouts of at most 15 s (the reason for each value beside it in preset.cpp;
//          the measured times in bench/RESULTS.md, "Pipeline").
//   paper  the paper's sizes where it gives them: ast-base, finetune-ast's paper preset (10 epochs,
//          lr 1e-5), the paper policy preset (U-Net 256-512-1024, ResNet-18, DDIM 16) at 240x320,
//          40 rollouts; 100 demos and 50 000 policy steps are our choice (days on a CPU).
// A preset is plain data: each stage's own Options struct (the one its subcommand fills), with the
// run's paths, seeds and threads left for the pipeline to fill per stage. Users override fields
// before running (--episodes, --rollouts, --policy-steps, `--set train_policy.lr=3e-4` for any
// setting, or a recorded run's with `--config run.json`); the Setting rows of a stage's options
// (base/option_table.h) are its fingerprint's settings.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "ipress/ast/ast_pretrain.h"
#include "ipress/ast/click_detector.h"
#include "ipress/base/option_table.h"
#include "ipress/diffusion/train.h"
#include "ipress/eval/rollouts.h"
#include "ipress/runs/collect.h"

namespace ipress::pipeline {

/// The sweep (PipelineOptions::sweep): evaluation latencies besides the preset's, the strategies
/// swept, and the fine-tuning epochs of the weaker click detector.
struct SweepOptions {
  std::vector<double> latencies_ms = {0, 150, 300};
  std::vector<std::string> strategies = {"soft-sensor", "deep-fusion-embedding"};
  int weak_finetune_epochs = 4;
};
const OptionTable<SweepOptions>& sweep_options();

struct PipelinePreset {
  /// The defaults every preset starts from: 40 demonstrations; finetune-ast with no step cap and
  /// no sound mixing unless the preset sets them; video of the first 2 rollouts.
  PipelinePreset();

  std::string name;
  runs::CollectOptions collect;
  ast::PretrainOptions pretrain;
  ast::FinetuneOptions finetune;
  diffusion::TrainOptions train;
  eval::EvaluateOptions evaluate;
  SweepOptions sweep;

  /// Every stage's settings (their Setting rows), keyed as in run.json's "preset":
  /// {"name", "collect", "pretrain_ast", "finetune_ast", "train_policy", "evaluate", "sweep"}.
  nlohmann::json to_json() const;
  /// Sets the fields j names (a run.json "preset" or part of one; older formats' sentinels are
  /// read as the defaults they meant). ipress::Error naming `where` and the key otherwise.
  void apply_json(const nlohmann::json& j, const std::string& where);
  /// One setting from "stage.key=value" (`pipeline --set`), e.g. "train_policy.lr=3e-4".
  void set(const std::string& assignment);
  /// A few human-readable lines, one per stage, for the start of a run.
  std::string describe() const;
};

/// "micro", "quick" or "paper"; ipress::Error listing the names otherwise.
PipelinePreset pipeline_preset(const std::string& name);

}  // namespace ipress::pipeline
