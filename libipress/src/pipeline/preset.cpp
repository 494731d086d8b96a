#include "ipress/pipeline/preset.h"

#include <cstdio>

#include "ipress/base/error.h"

namespace ipress::pipeline {
using json = nlohmann::json;

const OptionTable<SweepOptions>& sweep_options() {
  static const OptionTable<SweepOptions> table = [] {
    using T = SweepOptions;
    OptionTable<T> t("pipeline --sweep");
    t.add("latencies_ms", "", &T::latencies_ms, "evaluation latencies besides the preset's (ms)");
    t.add("strategies", "", &T::strategies, "the strategies swept");
    t.add("weak_finetune_epochs", "", &T::weak_finetune_epochs, "fine-tuning epochs of the weaker click detector");
    return t;
  }();
  return table;
}

PipelinePreset::PipelinePreset() {
  collect.episodes = 40;
  finetune.max_steps_per_epoch = 0;
  finetune.distractor_mix = 0.0;
  evaluate.video_first = 2;
}

namespace {

// The stages' parts of run.json's "preset": key, its options' rows, the preset's value.
template <class P, class F>
void for_each_stage(P& p, F f) {
  f("collect", runs::collect_options(), p.collect);
  f("pretrain_ast", ast::pretrain_options(), p.pretrain);
  f("finetune_ast", ast::finetune_options(), p.finetune);
  f("train_policy", diffusion::train_options(), p.train);
  f("evaluate", eval::evaluate_options(), p.evaluate);
  f("sweep", sweep_options(), p.sweep);
}

// run.json "preset" of version 1 wrote the settings' "the stage's own default" sentinels as values
// no stage accepts: they are the defaults they meant.
json without_sentinels(json j) {
  auto drop = [&](const char* stage, const char* key, const json& sentinel) {
    if (j.contains(stage) && j[stage].is_object() && j[stage].contains(key) && j[stage][key] == sentinel)
      j[stage].erase(key);
  };
  drop("train_policy", "encoder", "preset's");
  drop("train_policy", "lr", 0);
  drop("train_policy", "lr", 0.0);
  drop("evaluate", "time_limit_s", 0);
  drop("evaluate", "time_limit_s", 0.0);
  return j;
}

}  // namespace

json PipelinePreset::to_json() const {
  json j;
  j["name"] = name;
  for_each_stage(*this, [&](const char* key, const auto& table, const auto& value) { j[key] = table.to_json(value); });
  return j;
}

void PipelinePreset::apply_json(const json& given, const std::string& where) {
  if (!given.is_object()) throw Error(where + ": preset: expected an object, got " + given.dump());
  const json j = without_sentinels(given);
  for (const auto& [key, value] : j.items()) {
    if (key == "name") continue;
    bool known = false;
    auto apply = [&, k = key, v = value](const char* stage, const auto& table, auto& current) {
      if (k != stage) return;
      known = true;
      table.from_json(current, v, where + ": preset: " + stage);
    };
    for_each_stage(*this, apply);
    if (!known)
      throw Error(where + ": preset: " + key +
                  ": not a stage (known: collect, pretrain_ast, finetune_ast, train_policy, evaluate, sweep)");
  }
}

void PipelinePreset::set(const std::string& assignment) {
  const size_t dot = assignment.find('.'), eq = assignment.find('=');
  if (dot == std::string::npos || eq == std::string::npos || dot > eq)
    throw Error("pipeline: --set " + assignment + ": expected STAGE.KEY=VALUE, e.g. train_policy.lr=3e-4");
  const std::string stage = assignment.substr(0, dot), key = assignment.substr(dot + 1, eq - dot - 1);
  const std::string text = assignment.substr(eq + 1);
  bool known = false;
  for_each_stage(*this, [&](const char* name, const auto& table, auto& current) {
    if (stage != name) return;
    known = true;
    table.set_text(current, key, text, "pipeline: --set " + stage);
  });
  if (!known)
    throw Error("pipeline: --set " + assignment +
                ": unknown stage '" + stage + "' (known: collect, pretrain_ast, finetune_ast, train_policy, evaluate, sweep)");
}

std::string PipelinePreset::describe() const {
  auto num = [](double v) { return option_detail::number_text(v); };
  auto percent = [](double v) { return std::to_string(static_cast<int>(100 * v + 0.5)) + " %"; };
  std::string dims;
  for (int64_t d : train.down_dims) dims += (dims.empty() ? "" : "-") + std::to_string(d);
  const ast::FinetuneOptions& f = finetune;
  std::string ft = "preset " + f.preset + ", epochs " + (f.epochs > 0 ? std::to_string(f.epochs) : "preset's") +
                   ", batch " + std::to_string(f.batch) + ", ";
  ft += f.negatives_per_positive > 0 ? "balanced sampling (" + std::to_string(f.negatives_per_positive) + " negatives per positive)"
                                     : std::string("all windows");
  if (f.max_steps_per_epoch && *f.max_steps_per_epoch > 0)
    ft += ", at most " + std::to_string(*f.max_steps_per_epoch) + " steps per epoch";
  if (f.distractor_mix && *f.distractor_mix > 0) ft += ", foreign sounds mixed into " + percent(*f.distractor_mix) + " of the windows";
  if (f.motor_mix > 0) ft += ", motor sound into " + percent(f.motor_mix);
  std::string tp = "preset " + train.preset + ", encoder " + (train.encoder.empty() ? "preset's" : train.encoder) +
                   ", U-Net " + (dims.empty() ? "preset's" : dims) + ", " + std::to_string(train.steps) + " steps x batch " +
                   std::to_string(train.batch_size) + ", lr " + num(train.lr);
  if (train.keypoint_temperature > 0) tp += ", keypoint temperature " + num(train.keypoint_temperature);
  return "  collect       " + std::to_string(collect.episodes) + " demos, " + std::to_string(collect.image_height) + "x" +
         std::to_string(collect.image_width) + " images, button " + collect.button_type + ", valid fraction " +
         num(collect.valid_fraction) + "\n" +
         "  pretrain-ast  " + pretrain.preset + " (tstride " + std::to_string(pretrain.tstride) + "), " +
         std::to_string(pretrain.steps) + " steps x batch " + std::to_string(pretrain.batch) + "\n" +
         "  finetune-ast  " + ft + "\n" +
         "  train-policy  " + tp + "\n" +
         "  evaluate      " + std::to_string(evaluate.rollouts) + " rollouts per policy (time limit " +
         num(evaluate.expert.rollout.time_limit_s) + " s), audio latency " + num(evaluate.audio_latency_ms) + " ms\n";
}

PipelinePreset pipeline_preset(const std::string& name) {
  PipelinePreset p;
  p.name = name;
  if (name == "micro") {
    // Every stage runs for real, just very small: the integration test's preset.
    p.collect.episodes = 4;
    p.collect.image_height = 24;
    p.collect.image_width = 32;
    p.collect.valid_fraction = 0.25;
    p.pretrain.tstride = 10;
    p.pretrain.steps = 2;
    p.pretrain.batch = 2;
    p.pretrain.valid_per_class = 1;
    p.finetune.epochs = 1;
    p.finetune.max_steps_per_epoch = 2;
    p.finetune.batch = 2;
    p.finetune.probe = false;
    p.train.steps = 4;
    p.train.batch_size = 4;
    p.train.encoder = "tiny";
    p.train.down_dims = {16, 32, 64};
    p.train.warmup_steps = 2;
    p.train.ast_pooling = nn::AstPooling::PatchMax;  // as quick, so the tests run its path
    p.evaluate.rollouts = 2;
    p.evaluate.video_first = 0;
    p.evaluate.expert.rollout.time_limit_s = 4;
    p.sweep.weak_finetune_epochs = 1;  // the micro detector has 1 epoch of 2 steps; the sweep's has 1 too
  } else if (name == "quick") {
    // Sized for the 30-min goal on 2 cores (bench/RESULTS.md, "Pipeline"; two stages at a time
    // from a queue).
    // 80 demonstrations: with 40 the oracle's failures were the same start poses at every image
    // size (96x128, 120x160, 240x320: 72-75 %); 80 fixed the ones starting behind the button
    // (85 % at training seeds 1 and 3; bench/RESULTS.md, "Pipeline"). Costs ~1 min (collect,
    // features, validation windows); the capped fine-tuning epochs and policy steps are unchanged.
    // 72x96 frames for the small image encoder below: 1.4x the tiny encoder's training time at
    // 96x128 (5.2-5.8 min against 3.8-3.9 min per policy in the pipeline; small at 96x128 is 1.7x).
    p.collect.episodes = 80;
    p.collect.image_height = 72;
    p.collect.image_width = 96;
    p.collect.valid_fraction = 0.2;
    // Time stride 6: the only stride <= 10 whose patches tile all 298 frames (the press snap is in
    // the last 10 frames at the press step); 384 patches.
    p.pretrain.tstride = 6;
    p.pretrain.steps = 300;
    p.pretrain.batch = 8;
    p.pretrain.valid_per_class = 6;
    // With button_state held for the 3-s window after a press, ~33 % of the windows are positive,
    // so balanced sampling brings nothing. finetune-ast's quick preset: LP-FT at lr 2e-4 with
    // foreign-sound mixing 0.3 and 16 capped epochs (150 steps = 1 200 random windows each). The
    // detector learns the click in a sudden drop of the loss whose epoch depends on the seed: on this
    // preset's data 12 epochs reached valid F1 0.929 (FN 3.9 %) at its fine-tuning seed and 0.993
    // (0.9 %) at seed 1, 16 epochs 0.994 (0.9 %) (bench/RESULTS.md, "Click detector"). The 4 epochs
    // more cost ~3 min of the 30.
    p.finetune.epochs = 16;
    p.finetune.max_steps_per_epoch = 150;
    p.finetune.batch = 8;
    p.finetune.distractor_mix = 0.3;
    // The validation pass after epochs 4, 8, 12 and 16 instead of after each: 1004 valid windows
    // are 5.8 s a pass, 70 s of the run. The detector and its report's final metrics are the same.
    p.finetune.valid_every = 4;
    // 400 steps left every policy at 0 % success; at 1500 (lr 1e-4) the oracle reached 62-72 % with
    // two of six training seeds and 2-8 % with the others (3000 steps and a 4x larger U-Net added
    // nothing: bench/RESULTS.md, "Pipeline"). The four trainings run two at a time, one thread each.
    p.train.steps = 1500;
    p.train.batch_size = 32;
    // The small encoder (three convolutions, 32 keypoints) at 72x96: the tiny one (two, 16) at
    // 96x128 brought the fingertip down 12-20 mm beside the cap whenever a start lay far out on the
    // camera's viewing side and low (the cap's image row depends on both the offset and the
    // height): oracle 85 / 72 % on two draws of 40 start poses (training seed 1), against 98 / 88 %
    // for small at 72x96 and 95 / 82 % for small at 96x128. That is on one set of 80 demos; on the
    // pipeline's own set (seed 0) both encoders reach 48-70 %, equal within the intervals
    // (bench/RESULTS.md, "Pipeline").
    p.train.encoder = "small";
    p.train.warmup_steps = 100;
    // lr 1e-3 instead of train-policy's 1e-4 (Diffusion Policy's, for ~100x the steps): the oracle
    // at training seeds 1, 3, 5 went from 5, 5, 2 % (1e-4) over 15, 40, 80 % (3e-4) to 82, 72, 75 %
    // (bench/RESULTS.md, "Pipeline").
    p.train.lr = 1e-3;
    // Keypoint temperature 0.1 (logits x 10 before the spatial softmax): at 1 the keypoint conv
    // stays near its initial scale in 1500 steps, so the softmax over the 16x22 map stays flat and
    // the cap's position reaches the keypoints diluted. On this preset's demonstrations the oracle
    // at training seeds pipeline's, 1, 2 went from 55, 72, 80 % (T = 1) to 92, 90, 95 % (T = 0.1;
    // 0.25 gave 88 % at the pipeline's seed) (bench/RESULTS.md, "Pipeline", session 10).
    p.train.keypoint_temperature = 0.1;
    // Every strategy's low-dim input through a learned Linear to 32 per frame: the AST embedding
    // (192 values min-max-scaled one by one) otherwise outweighs the 64 image features in the
    // global condition. On the pipeline's seed-0 data and detector, pooled over three training
    // seeds: deep-fusion-embedding 61 % -> 79 %, deep-fusion-logits 43 % -> 78 %, soft-sensor
    // 91 % -> 89 %, oracle 93 % with it (the three-seed study, bench/RESULTS.md, "Study").
    p.train.low_dim_embed = 32;
    // The embedding strategies read the maximum over the AST's patch tokens, not its pooled
    // (cls + dist) output: the generic encoder's pooled output does not move when the click enters
    // the 3-s window (salience 1.2; its policies failed, 8 %), its patch tokens do (click probe F1
    // 0.87 -> 0.96). The three-seed study on the same data, ASTs and training seeds:
    // generic-embedding 13/5/5 % -> 55/57/55 %, deep-fusion-embedding 78/73/70 % -> 83/80/90 %
    // (whose fine-tuned pooled output hears the click already; it presses harder with patch-max,
    // W 1.77 -> 3.22 N); one recipe for both (bench/RESULTS.md, "Study", session 16).
    p.train.ast_pooling = nn::AstPooling::PatchMax;
    p.evaluate.rollouts = 40;
    p.evaluate.video_first = 2;
    p.evaluate.expert.rollout.time_limit_s = 15;
    // The sweep's weaker detector: 4 of the 16 epochs left it positive from the first ticks of
    // nearly every rollout (valid F1 0.62, FP 44 %), so both strategies it fed collapsed to 0 % and
    // the point separated nothing (bench/RESULTS.md, "Study", session 14); 8 is half the training.
    p.sweep.weak_finetune_epochs = 8;
  } else if (name == "paper") {
    p.collect.episodes = 100;
    p.pretrain.preset = "ast-base";
    p.pretrain.steps = 20000;
    p.pretrain.batch = 12;
    p.finetune.preset = "paper";
    p.train.preset = "paper";
    p.train.steps = 50000;
    p.train.batch_size = 64;
    p.evaluate.rollouts = 40;
  } else {
    throw Error("pipeline: unknown preset '" + name + "' (known: micro, quick, paper)");
  }
  return p;
}

}  // namespace ipress::pipeline
