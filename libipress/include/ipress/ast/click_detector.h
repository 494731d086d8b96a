#pragma once
// The click detector: an AST (nn/ast.h) fine-tuned on instrumented button-state labels
// (`ipress finetune-ast`); its checkpoints follow ast/checkpoint.h.
// The click detector has a ONE-logit head: p(pressed) = sigmoid(logit); predicted state =
// p >= threshold (0.5, stored as "click.threshold"). Loss: BCE-with-logits with
// pos_weight = #negative / #positive training windows (the class imbalance, stated in the report).
// Optionally balanced sampling instead of all windows (FinetuneOptions::negatives_per_positive).
// Linear probe: class-balanced logistic regression on the generic encoder's pooled embedding after
// its head LayerNorm (the features a head sees); the fine-tuned model's head starts as that probe
// (LP-FT, FinetuneOptions::head_from_probe).
// Training: windows in a per-epoch shuffled order (Generator::derive(seed, epoch)), SpecAugment
// (freq 24 bins, no time mask by default; masked cells at the dataset mean, i.e. 0 after normalisation:
// AST's 0 before normalisation is +2.6 std for the cell's quiet audio) in training only, AdamW,
// cosine schedule with linear warm-up, validation after every epoch. After each epoch the model +
// AdamW state is written to `out` (atomically), so --resume continues after the last full epoch
// with the same result as an uninterrupted run.
// Errors (ipress::Error): a checkpoint that is not an AST or whose input size is not the frontend's
// 298 x 128, a dataset without button_state, an empty train/valid split, no positive windows.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "ipress/ast/checkpoint.h"
#include "ipress/audio/ast_input.h"
#include "ipress/base/option_table.h"
#include "ipress/base/metrics.h"
#include "ipress/data/audio_windows.h"
#include "ipress/data/feature_cache.h"
#include "ipress/io/checkpoint.h"
#include "ipress/nn/ast.h"

namespace ipress::ast {


/// Steps from the press (first label 1) to the first positive prediction at or after it, over
/// the episodes that have a press.
struct LatencyStats {
  int64_t presses = 0, detected = 0;
  double mean_steps = 0, median_steps = 0, max_steps = 0;
};
LatencyStats detection_latency(const data::AudioWindows& windows, const std::vector<float>& prob, double threshold);

/// Where the errors of prob (one per window, in windows' flat order) are, relative to the press
/// onsets (steps t with label 1 after a 0 or at t = 0). A false negative at t is an onset error
/// when t is fewer than onset_steps after the latest onset <= t. A false positive at t is a contact
/// error when an onset follows within contact_steps, an after-press error when an onset precedes
/// it (the hold expired), else an early one. fp_episodes: the episodes with false positives, most
/// first (ties: episode order), at most max_episodes.
struct ErrorProfile {
  int64_t fn = 0, fn_onset = 0;
  int64_t fp = 0, fp_contact = 0, fp_after = 0;  // fp - fp_contact - fp_after are early
  std::vector<std::pair<std::string, int64_t>> fp_episodes;
};
ErrorProfile error_profile(const data::AudioWindows& windows, const std::vector<float>& prob, double threshold,
                           int onset_steps, int contact_steps, int max_episodes = 3);

struct FinetuneOptions {
  std::string data;      // demos.h5
  std::string init;      // AST checkpoint (generic encoder) to start from
  std::string out;       // ast_click.safetensors
  std::string report;    // JSON report (default: out with ".json" instead of ".safetensors")
  // Non-empty: also write the fine-tuned detector's feature cache for data (data/feature_cache.h,
  // what `ipress features --ast <out>` makes) from the final evaluation, which already ran the
  // model over every window. Needs every episode in /mask/train or /mask/valid and no balanced
  // sampling (whose train evaluation is a sample).
  std::string features_out;
  // Presets (fields left at 0 / unset take the preset's value):
  //   quick  lr 2e-4, 16 epochs of at most 150 steps, foreign-sound mixing 0.3: valid F1 0.994,
  //          FN 0.9 % on 80 demonstrations with ast-tiny at time stride 6 (bench/RESULTS.md,
  //          "Click detector"; lr 1e-4 for 14 epochs reached 0.963 / 2.2 % there)
  //   paper  the paper's recipe: lr 1e-5, 10 epochs over all windows, no mixing
  std::string preset = "quick";
  int epochs = 0;        // 0: preset's
  double lr = 0;         // 0: preset's
  int batch = 8;
  int threads = 0;       // <= 0: all cores
  bool resume = false;
  bool probe = true;     // linear probe on the init encoder's embeddings
  // Head initialised from that probe (LP-FT: linear probing, then fine-tuning, Kumar et al. 2022)
  // so fine-tuning starts from the generic encoder's best linear click detector instead of a
  // random head whose first gradients distort the features. false, or probe false: a fresh head.
  bool head_from_probe = true;
  // > 0: at most this many optimiser steps (random batches) per epoch; 0: all windows; unset: preset's
  std::optional<int64_t> max_steps_per_epoch;
  int stop_after_epochs = 0;  // > 0: return after this many epochs in this call (time-boxed runs; --resume continues)
  // The validation pass (every valid window through the model, the report's epoch_valid) after
  // every valid_every-th epoch and after the last epoch of the run and of each call. It changes
  // nothing but the report: the final model and its outputs are the same at every value.
  int valid_every = 1;
  double weight_decay = 1e-2;
  // SpecAugment: frequency masks as AST; no time masks by default: a time mask over the few
  // frames of the snap erases the evidence of a positive window (label noise), unlike in clip
  // classification where the event spans the clip.
  int freq_mask = 24, time_mask = 0;
  double threshold = 0.5;
  // Balanced sampling (> 0): each epoch trains on every positive window, every negative window
  // within hard_radius steps of a press (the snap is heard but the state is 0 again), and
  // negatives_per_positive x #positives other negatives drawn afresh; pos_weight is then
  // #sampled negatives / #positives. 0: every window every epoch (the paper's recipe).
  int negatives_per_positive = 0;
  int hard_radius = 3;
  // Press emphasis (> 1): the windows around each press onset p of the training split are drawn
  // press_emphasis times as often as the others in an epoch: the first onset_steps positives
  // (p .. p + onset_steps - 1: the snap lies in the last ~200 ms of the window, where a detector
  // fires late) and the contact_steps negatives before it (p - contact_steps .. p - 1: the
  // fingertip touches and compresses the cap; its tap is heard, but it is not a press yet).
  // These are where the errors are (bench/RESULTS.md, click detector). Measured at weight 4 on
  // the quick pipeline's data: no gain (valid F1 0.875 after 11 of 14 epochs against 0.875 at
  // epoch 12 without), so 1 (every window alike) is the default of both presets.
  int press_emphasis = 0;  // 0: the preset's (1 in both)
  int onset_steps = 2;
  int contact_steps = 7;
  // Foreign-sound mixing: with this probability a training window gets a random 3-s segment of a
  // distractor track added (power addition per mel bin: log(e^a + e^b)), label unchanged. The
  // track is the cell microphone's own distractor process (foreign clicks, knocks, voice-like
  // bursts, audio/microphone.h) at distractor_rate_hz with no room or motor sound, 120 s, seeded by
  // seed. In 40 demonstrations a handful of distractors occur; a detector that never saw a foreign
  // click in a negative window calls every click a press (measured: 30 of 361 valid negatives).
  // It pays only with enough steps (bench/RESULTS.md): at 5 x 1200 windows mix 0.5 gave valid F1
  // 0.866 against 0.922 without (which plateaus there, its false positives all distractor windows);
  // at 8 x 1200 windows mix 0.3 gave 0.966, at 14 x 1200 0.991 (FN 1.7 %, FP 0). Unset: preset's.
  std::optional<double> distractor_mix;
  double distractor_rate_hz = 0.7;
  // Motor-sound mixing: with this probability a training window (either label) gets a random 3-s
  // segment of a track of the robot's own motion sound added the same way. The expert retracts
  // after every press and approaches differently, so the motor sound tells the label apart in the
  // demonstrations: a detector keyed on it fires when a policy moves like a retraction. The track
  // (motor_track_fbank) moves at constant speeds drawn up to motor_max_speed_mps, in segments
  // of 0.3-3 s, some at rest. Off (0) unless set: at 0.5 and 12 epochs one of two seeds learnt the
  // click by epoch 6 (valid F1 0.99), the other not by epoch 12 (bench/RESULTS.md).
  double motor_mix = 0;
  double motor_max_speed_mps = 0.075;
  // With balanced sampling the linear probe is trained, and the train-split metrics are computed,
  // on one balanced draw of the training windows (seed-derived; the valid split is always whole).
  uint64_t seed = 0;
  bool quiet = false;    // no printed table
};


struct FinetuneReport {
  int64_t train_windows = 0, valid_windows = 0, train_positive = 0, valid_positive = 0;
  double pos_weight = 1;
  bool balanced = false;
  int64_t epoch_windows = 0;  // windows trained per epoch
  int press_emphasis = 1;     // draw weight of the windows around a press (FinetuneOptions)
  int64_t emphasised_windows = 0;  // training windows with that weight
  int64_t train_eval_windows = 0;  // windows behind the train metrics and the probe's training set
  int epochs = 0;
  double lr = 0;
  std::vector<double> epoch_loss;      // mean training loss per epoch
  std::vector<BinaryMetrics> epoch_valid;
  std::vector<int> epoch_valid_epochs;  // the epoch (1-based) of each epoch_valid entry
  BinaryMetrics train, valid;
  LatencyStats valid_latency, train_latency;
  ErrorProfile valid_errors, train_errors;  // train: only when the train metrics cover all windows
  int onset_steps = 2, contact_steps = 7;   // the error profile's bounds (FinetuneOptions)
  bool probed = false;
  bool head_from_probe = false;  // the click head started as the probe (LP-FT)
  double distractor_mix = 0;     // probability of foreign-sound mixing per training window
  double motor_mix = 0;          // probability of motor-sound mixing per training window
  BinaryMetrics probe_train, probe_valid;
  double train_seconds = 0, windows_per_second = 0;
  std::string json() const;
  std::string table() const;
};

/// Runs the fine-tuning (see the top of this file); writes out + report; returns the report.
FinetuneReport finetune_ast(const FinetuneOptions& options);

/// The rows of FinetuneOptions (base/option_table.h): `ipress finetune-ast`'s flags and the
/// pipeline's "finetune_ast" settings.
const OptionTable<FinetuneOptions>& finetune_options();

}  // namespace ipress::ast
