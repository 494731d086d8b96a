#pragma once
// `ipress evaluate`: closed-loop rollouts of a policy in the simulated cell -> a rollouts file
// (data/dataset.h layout, kind "rollouts", episodes /data/rollout_<i>).
//
// Rollout i: seed = runs::episode_seed(run seed, i); start pose drawn uniformly from the collection
// box (sim::sample_start_pos with Generator::derive(seed_i, 200), exactly as the expert's
// demonstrations draw theirs); control at the cell's rate (10 Hz) in simulated time through
// cell::run_episode with end_when_retracted. Success = pressed, then retracted by
// expert.rollout.retract_height_m above the cap, within expert.rollout.time_limit_s; a protective
// stop or a timeout is a failure. Results depend only on the seed: rollouts run on `threads`
// workers (one SimCell and one policy instance each) and are written in index order.
//
// File contents beyond the dataset layout:
//   /data/rollout_<i> attrs  time_to_press_s (-1 if never pressed), images ("full" | "mean_1x1":
//                            past --video-first K the frames are stored as their 1x1 mean colour)
//   /data attrs              policy, strategy, seed, rollouts, successes, success_rate,
//                            condition and training_seed (when given), audio_latency_ms and
//                            audio_latency_effective_ms (mean over ticks, the resampler's lag
//                            included; policies that hear an AST),
//                            success_ci95_lower/upper (Beta(1,1) prior, equal-tailed),
//                            success_posterior_mean, protective_stops, timeouts, and over the
//                            successful rollouts peak_fz_n_median/_q1/_q3 (absent when there are
//                            none; then peak_fz_note says so); env = runs::collection_env_json(), the
//                            same JSON `ipress collect` writes, so wasserstein-report matches it.
// Errors (ipress::Error, nothing left at out): rollouts < 1, threads < 1, video_first < -1, empty
// or existing out (without overwrite), a bad cell/expert config, the first error of a rollout.
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "ipress/base/metrics.h"
#include "ipress/base/option_table.h"
#include "ipress/cell/rollout.h"
#include "ipress/sim/cell_config.h"
#include "ipress/sim/expert.h"

namespace ipress::sim {
class SimCell;
}

namespace ipress::eval {

struct EvaluateOptions;

/// Where the rollouts run when not in the simulated cell (both functions empty = the simulator):
/// the real cell (runs/real_cell_runs.h; evaluate() fills it for --cell). env: the /data attr env;
/// make: one cell per worker, given the final options (the policy's image size).
struct CellBackend {
  std::function<std::string(const EvaluateOptions&)> env;
  std::function<std::unique_ptr<cell::Cell>(const EvaluateOptions&, int worker)> make;
  std::string button_type;  // the episodes' button_type attribute
};

struct EvaluateOptions {
  int64_t rollouts = 40;
  std::string out;
  uint64_t seed = 0;
  int threads = 1;
  int64_t video_first = -1;  // full frames for the first K rollouts only; -1 = all
  bool overwrite = false;
  bool resume = false;       // reuse the finished rollouts of an interrupted run (data/episode_store.h)
  bool progress = true;      // bar on a terminal, one summary line otherwise
  sim::CellConfig cell;      // must equal the expert dataset's cell for wasserstein-report
  sim::ExpertConfig expert;  // start box, time limit, retract height (and the expert itself)
  std::string policy_name;   // /data attr policy
  std::string strategy;      // /data attr strategy ("expert" for the scripted expert)
  /// /data attr condition: "" for a study's main condition, else what differs (e.g. "audio latency
  /// 150 ms"); wasserstein-report tabulates such evaluations apart from the main ranking.
  std::string condition;
  std::string training_seed;  // /data attr training_seed (evaluate_checkpoint: the checkpoint's)
  /// What the policy is, for --resume: rollouts of another policy are never mixed in
  /// (evaluate_checkpoint: the content hashes of the checkpoint and its AST).
  std::string policy_identity;
  double audio_latency_ms = 50;  // what the policy hears ends this long before "now" (soft-sensor)
  /// Set by evaluate_checkpoint for policies that hear an AST (eval/live_audio.h probe); < 0: none.
  double audio_latency_effective_s = -1;
  // sampler of a Diffusion Policy: DDIM with the checkpoint's K steps unless overridden, or DDPM over
  // all 100 training steps (slower; Diffusion Policy's training-time sampler)
  int64_t inference_steps = 0;  // DDIM steps; 0 = the checkpoint's num_inference_steps
  bool ddpm = false;
  /// What evaluate() runs: the scripted expert, or the policy checkpoint with its AST ("" = the
  /// path the checkpoint records).
  bool scripted_expert = false;
  std::string policy_path, ast_path;
  /// The real cell: ur://HOST[:PORT] and its config file (runs/real_cell_runs.h); "" = simulator.
  std::string cell_url, cell_config_path;
  CellBackend backend;  // set by evaluate() from cell_url
};

/// Creates the policy of one worker (called once per worker thread, on that thread). The policy
/// is reset by run_episode at the start of every rollout.
using PolicyFactory = std::function<std::unique_ptr<cell::Policy>(cell::Cell& cell, int worker)>;

struct EvaluationSummary {
  int64_t rollouts = 0, protective_stops = 0, timeouts = 0;
  SuccessRate success;
  std::optional<SampleSummary> peak_fz;  // over the successful rollouts
  double seconds = 0;                    // wall time (printed only)
};

/// The policy identity evaluate_checkpoint records (EvaluateOptions::policy_identity, /data
/// run_identity's "policy"): the checkpoint's content hash, then " ast " and the AST's when the
/// policy hears one.
std::string policy_identity(const std::string& policy_hash, const std::string& ast_hash);
/// The AST's content hash in such an identity ("" when it names none).
std::string identity_ast_hash(const std::string& identity);

/// Runs the rollouts and writes options.out: crash-safe and resumable (data/episode_store.h; each
/// rollout a part as soon as it ends, the file assembled when all have).
EvaluationSummary evaluate_policy(const EvaluateOptions& options, const PolicyFactory& factory);

/// The scripted expert through the same loop (policy "expert", strategy "expert").
EvaluationSummary evaluate_expert(EvaluateOptions options);

/// A trained policy checkpoint (diffusion/policy.h, written by `ipress train-policy`) through the
/// same loop: per worker its own copy of the policy in eval mode; observation history of To frames
/// (wrist image + the strategy's low-dim input), DDIM sampling seeded per rollout
/// (Generator::derive(rollout seed, 300)), the first action of each prediction executed per tick.
/// options.cell's image size is taken from the policy; policy_name defaults to the file's stem.
/// Strategies: vision-only; oracle (the true button state); soft-sensor: the click detector
/// ast_path (an AST checkpoint of task "click" with one logit, from finetune-ast) on the live mic
/// stream (eval/live_audio.h, options.audio_latency_ms, the checkpoint's norm stats) gives the
/// predicted state sigmoid(logit) >= click.threshold in place of the instrumented one; the
/// AST-feature strategies (deep-fusion-*, generic-embedding) get the live AST's logits or embedding.
/// What the policy received besides the image is stored per step as obs/policy_input.
/// ipress::Error (before any output) for a missing file, a checkpoint that is not a diffusion
/// policy, a policy without its AST ("missing its AST"), an AST whose content hash, task or output
/// size differs from the one the policy was trained with.
EvaluationSummary evaluate_checkpoint(EvaluateOptions options, const std::string& policy_path,
                                      const std::string& ast_path = "");

/// `ipress evaluate`: evaluate_expert or evaluate_checkpoint(options, policy_path, ast_path).
EvaluationSummary evaluate(const EvaluateOptions& options);

/// The rows of EvaluateOptions (base/option_table.h): `ipress evaluate`'s flags and the
/// pipeline's "evaluate" settings. The cell's button is a Run row: an evaluation's cell must be
/// its expert dataset's, and the pipeline records it beside.
const OptionTable<EvaluateOptions>& evaluate_options();

/// "expert: 40 rollouts, SR 100% [93,100], peak Fz median 3.41 N [q1 3.1, q3 3.8], 0 stops, 0 timeouts"
std::string format_summary(const std::string& name, const EvaluationSummary& summary);

}  // namespace ipress::eval
