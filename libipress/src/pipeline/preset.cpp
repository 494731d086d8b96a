#include "ipress/pipeline/preset.h"

#include <cstdio>
#include <nlohmann/json.hpp>

#include "ipress/base/error.h"

namespace ipress::pipeline {

std::string PipelinePreset::to_json() const {
  nlohmann::json j;
  j["name"] = name;
  j["collect"] = {{"episodes", episodes},
                  {"image_height", image_height},
                  {"image_width", image_width},
                  {"valid_fraction", valid_fraction},
                  {"button_type", button_type}};
  j["pretrain_ast"] = {{"preset", ast_preset},          {"tstride", ast_tstride}, {"fstride", ast_fstride},
                       {"steps", pretrain_steps},       {"batch", pretrain_batch},
                       {"valid_per_class", pretrain_valid_per_class}, {"mix", pretrain_mix},
                       {"freq_mask", pretrain_freq_mask}, {"time_mask", pretrain_time_mask}};
  j["finetune_ast"] = {{"preset", finetune_preset},
                       {"epochs", finetune_epochs},
                       {"max_steps_per_epoch", finetune_max_steps_per_epoch},
                       {"batch", finetune_batch},
                       {"negatives_per_positive", negatives_per_positive},
                       {"probe", finetune_probe},
                       {"distractor_mix", finetune_distractor_mix},
                       {"motor_mix", finetune_motor_mix},
                       {"press_emphasis", finetune_press_emphasis}};
  j["train_policy"] = {{"preset", policy_preset},
                       {"steps", policy_steps},
                       {"batch", policy_batch},
                       {"encoder", policy_encoder.empty() ? std::string("preset's") : policy_encoder},
                       {"down_dims", policy_down_dims},
                       {"warmup_steps", policy_warmup_steps},
                       {"crop_fraction", policy_crop_fraction},
                       {"keypoint_temperature", policy_keypoint_temperature},
                       {"lr", policy_lr}};
  // Only when set, so that records of runs made before the field existed stay valid.
  if (policy_pad_after >= 0) j["train_policy"]["pad_after"] = policy_pad_after;
  if (policy_low_dim_embed > 0) j["train_policy"]["low_dim_embed"] = policy_low_dim_embed;
  // (recorded in the settings of the embedding strategies' trainings only: pipeline.cpp)
  if (policy_ast_pooling != nn::AstPooling::Cls) j["train_policy"]["ast_pooling"] = nn::ast_pooling_name(policy_ast_pooling);
  j["evaluate"] = {{"rollouts", rollouts},
                   {"video_first", video_first},
                   {"audio_latency_ms", audio_latency_ms},
                   {"time_limit_s", rollout_time_limit_s}};
  j["sweep"] = {{"latencies_ms", sweep_latencies_ms}, {"strategies", sweep_strategies},
                {"weak_finetune_epochs", weak_finetune_epochs}};
  return j.dump();
}

std::string PipelinePreset::describe() const {
  char buf[1024];
  std::string dims;
  for (int64_t d : policy_down_dims) dims += (dims.empty() ? "" : "-") + std::to_string(d);
  std::string limit = rollout_time_limit_s > 0 ? std::to_string(static_cast<int>(rollout_time_limit_s)) + " s"
                                               : std::string("cell default");
  char lr[32] = "preset's";
  if (policy_lr > 0) std::snprintf(lr, sizeof lr, "%g", policy_lr);
  std::string lr_text = lr;
  if (policy_keypoint_temperature > 0) {
    char t[48];
    std::snprintf(t, sizeof t, ", keypoint temperature %g", policy_keypoint_temperature);
    lr_text += t;
  }
  std::snprintf(buf, sizeof buf,
                "  collect       %lld demos, %dx%d images, button %s, valid fraction %.2f\n"
                "  pretrain-ast  %s (tstride %lld), %lld steps x batch %d\n"
                "  finetune-ast  preset %s, epochs %s, batch %d, %s%s%s%s\n"
                "  train-policy  preset %s, encoder %s, U-Net %s, %lld steps x batch %lld, lr %s\n"
                "  evaluate      %lld rollouts per policy (time limit %s), audio latency %.0f ms\n",
                static_cast<long long>(episodes), image_height, image_width, button_type.c_str(), valid_fraction,
                ast_preset.c_str(), static_cast<long long>(ast_tstride), static_cast<long long>(pretrain_steps),
                pretrain_batch, finetune_preset.c_str(),
                finetune_epochs > 0 ? std::to_string(finetune_epochs).c_str() : "preset's", finetune_batch,
                negatives_per_positive > 0
                    ? ("balanced sampling (" + std::to_string(negatives_per_positive) + " negatives per positive)").c_str()
                    : "all windows",
                finetune_max_steps_per_epoch > 0
                    ? (", at most " + std::to_string(finetune_max_steps_per_epoch) + " steps per epoch").c_str()
                    : "",
                finetune_distractor_mix > 0
                    ? (", foreign sounds mixed into " + std::to_string(static_cast<int>(100 * finetune_distractor_mix + 0.5)) +
                       " % of the windows").c_str()
                    : "",
                finetune_motor_mix > 0
                    ? (", motor sound into " + std::to_string(static_cast<int>(100 * finetune_motor_mix + 0.5)) + " %").c_str()
                    : "",
                policy_preset.c_str(), policy_encoder.empty() ? "preset's" : policy_encoder.c_str(),
                dims.empty() ? "preset's" : dims.c_str(), static_cast<long long>(policy_steps),
                static_cast<long long>(policy_batch),
                lr_text.c_str(),
                static_cast<long long>(rollouts), limit.c_str(),
                audio_latency_ms);
  return buf;
}

PipelinePreset pipeline_preset(const std::string& name) {
  PipelinePreset p;
  p.name = name;
  if (name == "micro") {
    // Every stage runs for real, just very small: the integration test's preset.
    p.episodes = 4;
    p.image_height = 24;
    p.image_width = 32;
    p.valid_fraction = 0.25;
    p.ast_tstride = 10;
    p.pretrain_steps = 2;
    p.pretrain_batch = 2;
    p.pretrain_valid_per_class = 1;
    p.finetune_epochs = 1;
    p.finetune_max_steps_per_epoch = 2;
    p.finetune_batch = 2;
    p.finetune_probe = false;
    p.policy_steps = 4;
    p.policy_batch = 4;
    p.policy_encoder = "tiny";
    p.policy_down_dims = {16, 32, 64};
    p.policy_warmup_steps = 2;
    p.policy_ast_pooling = nn::AstPooling::PatchMax;  // as quick, so the tests run its path
    p.rollouts = 2;
    p.video_first = 0;
    p.rollout_time_limit_s = 4;
    p.weak_finetune_epochs = 1;  // the micro detector has 1 epoch of 2 steps; the sweep's has 1 too
  } else if (name == "quick") {
    // Sized for the 30-min goal on 2 cores (bench/RESULTS.md, "Pipeline"; two stages at a time
    // from a queue).
    // 80 demonstrations: with 40 the oracle's failures were the same start poses at every image
    // size (96x128, 120x160, 240x320: 72-75 %); 80 fixed the ones starting behind the button
    // (85 % at training seeds 1 and 3; bench/RESULTS.md, "Pipeline"). Costs ~1 min (collect,
    // features, validation windows); the capped fine-tuning epochs and policy steps are unchanged.
    // 72x96 frames for the small image encoder below: 1.4x the tiny encoder's training time at
    // 96x128 (5.2-5.8 min against 3.8-3.9 min per policy in the pipeline; small at 96x128 is 1.7x).
    p.episodes = 80;
    p.image_height = 72;
    p.image_width = 96;
    p.valid_fraction = 0.2;
    // Time stride 6: the only stride <= 10 whose patches tile all 298 frames (the press snap is in
    // the last 10 frames at the press step); 384 patches.
    p.ast_tstride = 6;
    p.pretrain_steps = 300;
    p.pretrain_batch = 8;
    p.pretrain_valid_per_class = 6;
    // With button_state held for the 3-s window after a press, ~33 % of the windows are positive,
    // so balanced sampling brings nothing. finetune-ast's quick preset: LP-FT at lr 2e-4 with
    // foreign-sound mixing 0.3 and 16 capped epochs (150 steps = 1 200 random windows each). The
    // detector learns the click in a sudden drop of the loss whose epoch depends on the seed: on this
    // preset's data 12 epochs reached valid F1 0.929 (FN 3.9 %) at its fine-tuning seed and 0.993
    // (0.9 %) at seed 1, 16 epochs 0.994 (0.9 %) (bench/RESULTS.md, "Click detector"). The 4 epochs
    // more cost ~3 min of the 30.
    p.finetune_epochs = 16;
    p.finetune_max_steps_per_epoch = 150;
    p.finetune_batch = 8;
    p.finetune_distractor_mix = 0.3;
    // 400 steps left every policy at 0 % success; at 1500 (lr 1e-4) the oracle reached 62-72 % with
    // two of six training seeds and 2-8 % with the others (3000 steps and a 4x larger U-Net added
    // nothing: bench/RESULTS.md, "Pipeline"). The four trainings run two at a time, one thread each.
    p.policy_steps = 1500;
    p.policy_batch = 32;
    // The small encoder (three convolutions, 32 keypoints) at 72x96: the tiny one (two, 16) at
    // 96x128 brought the fingertip down 12-20 mm beside the cap whenever a start lay far out on the
    // camera's viewing side and low (the cap's image row depends on both the offset and the
    // height): oracle 85 / 72 % on two draws of 40 start poses (training seed 1), against 98 / 88 %
    // for small at 72x96 and 95 / 82 % for small at 96x128. That is on one set of 80 demos; on the
    // pipeline's own set (seed 0) both encoders reach 48-70 %, equal within the intervals
    // (bench/RESULTS.md, "Pipeline").
    p.policy_encoder = "small";
    p.policy_warmup_steps = 100;
    // lr 1e-3 instead of train-policy's 1e-4 (Diffusion Policy's, for ~100x the steps): the oracle
    // at training seeds 1, 3, 5 went from 5, 5, 2 % (1e-4) over 15, 40, 80 % (3e-4) to 82, 72, 75 %
    // (bench/RESULTS.md, "Pipeline").
    p.policy_lr = 1e-3;
    // Keypoint temperature 0.1 (logits x 10 before the spatial softmax): at 1 the keypoint conv
    // stays near its initial scale in 1500 steps, so the softmax over the 16x22 map stays flat and
    // the cap's position reaches the keypoints diluted. On this preset's demonstrations the oracle
    // at training seeds pipeline's, 1, 2 went from 55, 72, 80 % (T = 1) to 92, 90, 95 % (T = 0.1;
    // 0.25 gave 88 % at the pipeline's seed) (bench/RESULTS.md, "Pipeline", session 10).
    p.policy_keypoint_temperature = 0.1;
    // Every strategy's low-dim input through a learned Linear to 32 per frame: the AST embedding
    // (192 values min-max-scaled one by one) otherwise outweighs the 64 image features in the
    // global condition. On the pipeline's seed-0 data and detector, pooled over three training
    // seeds: deep-fusion-embedding 61 % -> 79 %, deep-fusion-logits 43 % -> 78 %, soft-sensor
    // 91 % -> 89 %, oracle 93 % with it (the three-seed study, bench/RESULTS.md, "Study").
    p.policy_low_dim_embed = 32;
    // The embedding strategies read the maximum over the AST's patch tokens, not its pooled
    // (cls + dist) output: the generic encoder's pooled output does not move when the click enters
    // the 3-s window (salience 1.2; its policies failed, 8 %), its patch tokens do (click probe F1
    // 0.87 -> 0.96). The three-seed study on the same data, ASTs and training seeds:
    // generic-embedding 13/5/5 % -> 55/57/55 %, deep-fusion-embedding 78/73/70 % -> 83/80/90 %
    // (whose fine-tuned pooled output hears the click already; it presses harder with patch-max,
    // W 1.77 -> 3.22 N); one recipe for both (bench/RESULTS.md, "Study", session 16).
    p.policy_ast_pooling = nn::AstPooling::PatchMax;
    p.rollouts = 40;
    p.video_first = 2;
    p.rollout_time_limit_s = 15;
    // The sweep's weaker detector: 4 of the 16 epochs left it positive from the first ticks of
    // nearly every rollout (valid F1 0.62, FP 44 %), so both strategies it fed collapsed to 0 % and
    // the point separated nothing (bench/RESULTS.md, "Study", session 14); 8 is half the training.
    p.weak_finetune_epochs = 8;
  } else if (name == "paper") {
    p.episodes = 100;
    p.ast_preset = "ast-base";
    p.pretrain_steps = 20000;
    p.pretrain_batch = 12;
    p.finetune_preset = "paper";
    p.policy_preset = "paper";
    p.policy_steps = 50000;
    p.policy_batch = 64;
    p.rollouts = 40;
  } else {
    throw Error("pipeline: unknown preset '" + name + "' (known: micro, quick, paper)");
  }
  return p;
}

}  // namespace ipress::pipeline
