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
// A preset is plain data: users override fields (--episodes, --rollouts, --policy-steps) before
// running, and the settings that shape a stage's output go into that stage's fingerprint.
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/ast/ast_pretrain.h"
#include "ipress/nn/ast.h"

namespace ipress::pipeline {

struct PipelinePreset {
  std::string name;
  // collect
  int64_t episodes = 40;
  int image_height = 240, image_width = 320;
  double valid_fraction = 0.1;
  std::string button_type = "tactile_12mm";
  // pretrain-ast (ast/ast_pretrain.h)
  std::string ast_preset = "ast-tiny";
  int64_t ast_tstride = 0, ast_fstride = 0;  // 0: the preset's
  int64_t pretrain_steps = 300;
  int pretrain_batch = 8;
  int pretrain_valid_per_class = 8;
  double pretrain_mix = ast::PretrainOptions{}.mix_probability;  // multi-label mixtures
  int pretrain_freq_mask = ast::PretrainOptions{}.freq_mask;     // SpecAugment (-1: the corpus's)
  int pretrain_time_mask = ast::PretrainOptions{}.time_mask;
  // finetune-ast (ast/click_detector.h)
  std::string finetune_preset = "quick";
  int finetune_epochs = 0;                  // 0: finetune preset's
  int64_t finetune_max_steps_per_epoch = 0;  // 0: all
  int finetune_batch = 8;
  int negatives_per_positive = 0;           // 0: every window every epoch
  bool finetune_probe = true;
  double finetune_distractor_mix = 0;       // FinetuneOptions::distractor_mix
  double finetune_motor_mix = 0;            // FinetuneOptions::motor_mix
  int finetune_press_emphasis = 0;          // FinetuneOptions::press_emphasis (0: finetune preset's)
  // train-policy (diffusion/train.h)
  std::string policy_preset = "quick";
  int64_t policy_steps = 1000;
  int64_t policy_batch = 64;
  std::string policy_encoder;               // "" keeps the policy preset's (resnet18)
  std::vector<int64_t> policy_down_dims;    // empty keeps the policy preset's
  int64_t policy_warmup_steps = 500;
  double policy_lr = 0;                     // 0: train-policy's (1e-4)
  double policy_crop_fraction = 0;          // 0: the policy preset's 0.9 (TrainOptions::crop_fraction)
  double policy_keypoint_temperature = 0;   // 0: Diffusion Policy's 1 (TrainOptions::keypoint_temperature)
  int64_t policy_pad_after = -1;            // -1: Diffusion Policy's Ta - 1 (TrainOptions::pad_after)
  int64_t policy_low_dim_embed = 0;         // 0: low-dim input concatenated as is (TrainOptions::low_dim_embed)
  nn::AstPooling policy_ast_pooling = nn::AstPooling::Cls;  // the embedding strategies' (TrainOptions::ast_pooling)
  // evaluate (eval/rollouts.h)
  int64_t rollouts = 40;
  int64_t video_first = 2;                  // full frames for the first K rollouts (-1 = all)
  double audio_latency_ms = 50;
  double rollout_time_limit_s = 0;          // 0: the cell's default (cell/rollout.h)
  // the sweep (PipelineOptions::sweep): evaluation latencies besides audio_latency_ms, and the
  // fine-tuning epochs of the weaker click detector
  std::vector<double> sweep_latencies_ms = {0, 150, 300};
  std::vector<std::string> sweep_strategies = {"soft-sensor", "deep-fusion-embedding"};
  int weak_finetune_epochs = 4;

  /// All fields as a JSON object (run.json "config", the printed parameters).
  std::string to_json() const;
  /// A few human-readable lines, one per stage, for the start of a run.
  std::string describe() const;
};

/// "micro", "quick" or "paper"; ipress::Error listing the names otherwise.
PipelinePreset pipeline_preset(const std::string& name);

}  // namespace ipress::pipeline
