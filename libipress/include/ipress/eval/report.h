#pragma once
// The Wasserstein report: each evaluated policy's peak-Fz sample (successful rollouts) against the
// expert's (successful demonstrations), ranked by the 1-Wasserstein distance, beside the paper's
// numbers. What `ipress wasserstein-report` writes.
//
// Inputs (layout in datasets/SCHEMA.md, read with data::DatasetReader): the expert dataset (kind
// "demos", /data/demo_<i>) and eval files (kind "rollouts", /data/rollout_<i>); every episode
// carries the attributes `success` and `peak_fz` (N); /data carries `env` (the cell's JSON). Eval
// files name their policy in /data attrs `policy` and `strategy` (both optional string attributes:
// the name defaults to the file's stem; the strategy selects the paper's numbers).
//
// Several evaluations of one policy (the same /data policy name and condition, e.g. one per
// training seed from `ipress pipeline --seeds N`) form one row: per-seed and pooled success, the
// pooled W1 with a bootstrap interval and, between rows, the probability that one's W1 is lower
// (eval/study.h). Rows with a condition (a latency sweep, a weaker detector) get their own table.
// The AST each evaluation heard is read from its /data run_identity (the content hash `evaluate`
// records beside the policy's): the report says which rows' seeds each heard their own click
// detector (pipeline --detector-draws), whose per-seed spread then includes the detector's draw.
//
// Errors (ipress::Error, naming the file): the reader's (not HDF5, not ipress, schema version,
// missing attributes), the wrong kind, no episodes, a non-finite peak force, an expert without any successful
// demonstration, an eval file whose cell configuration differs from the expert's (env member
// "cell", or the whole env if either lacks it; the message names both files and the differing keys). A policy with 0 successful rollouts is not an error: its W1 and force
// statistics are empty (std::nullopt) and the outputs say "W undefined (no successful rollouts)".
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ipress/base/metrics.h"
#include "ipress/data/summary.h"
#include "ipress/eval/study.h"

namespace ipress::eval {

/// What the paper reports for a strategy (Section V), shown beside ours.
struct PaperNumbers {
  double median_peak_fz_n = 0;
  std::optional<double> w1_n;  // none for the expert
  std::string success_rate;    // "45-55 %" as printed in the paper; empty where it gives none
};
/// The paper's numbers for "expert", "generic-embedding", "deep-fusion-embedding",
/// "deep-fusion-logits", "soft-sensor"; std::nullopt for anything else.
std::optional<PaperNumbers> paper_numbers(const std::string& strategy);

/// One evaluation file (or the expert's dataset): its own statistics.
struct PolicyResult {
  std::string name;      // display name
  std::string strategy;  // "expert" for the expert; may be empty if the eval file does not say
  std::string file;      // the file it was read from
  SuccessRate success;   // over all episodes of the file
  std::vector<std::string> episodes;     // names of the successful episodes ("rollout_3")
  std::vector<double> peak_fz_n;         // their peak forces, same order
  std::optional<SampleSummary> forces;   // summary of peak_fz_n; nullopt when empty
  std::optional<double> w1_n;            // W1 to the expert's sample; nullopt when undefined
  std::optional<PaperNumbers> paper;
  // how the episodes ended (all of them): pressed at all, protective stops, timeouts
  int64_t pressed = 0, protective_stops = 0, timeouts = 0;
  data::PolicyInputScore input;  // rollouts: what the policy received (the soft-sensor's detector)
  // rollouts only, from /data attributes written by `ipress evaluate` (empty / nullopt when absent)
  std::string training_seed;                  // the policy's training seed (its checkpoint's)
  std::string ast_hash;                       // content hash of the AST it heard (from /data run_identity; "" without)
  std::string condition;                      // "" = the study's main condition; else e.g. "audio latency 150 ms"
  std::optional<uint64_t> eval_seed;          // /data seed: the start poses
  std::optional<double> audio_latency_ms, audio_latency_effective_ms;
  SeedOutcomes outcomes;                      // per episode in file order (success, peak force)
};

/// One policy over its training seeds: the evaluation files of one (name, condition).
struct StrategyRow {
  std::string name, strategy, condition;
  std::vector<PolicyResult> seeds;     // one per evaluation file, in input order
  SuccessRate success;                 // pooled over every rollout of every seed
  SeedSpread seed_success;             // over the seeds' success rates
  SeedSpread seed_w1;                  // over the seeds with a defined W1
  std::vector<double> peak_fz_n;       // the successful rollouts of all seeds
  std::vector<int> peak_seed;          // the seed index of each
  std::optional<SampleSummary> forces;
  std::optional<double> w1_n;          // pooled W1 to the expert; nullopt without successes
  std::optional<std::pair<double, double>> w1_ci95;  // bootstrap (eval/study.h); nullopt if never defined
  int64_t w1_undefined_replicates = 0;
  int64_t pressed = 0, protective_stops = 0, timeouts = 0;
  /// Summed over the seeds (latency: the median of the seeds' medians); the detector's score in the loop.
  data::PolicyInputScore input;
  /// Distinct ASTs its seeds heard (ast_hash): 0 for a policy without one (or files without the
  /// record), 1 when the seeds share a detector, > 1 with a detector per seed (pipeline --detector-draws).
  int64_t asts = 0;
  std::optional<PaperNumbers> paper;
};

struct ReportOptions {
  int64_t bootstrap_replicates = 2000;
  uint64_t bootstrap_seed = 20261220;
  /// Shown at the top of report.md and in report.json "provenance", in order (e.g. commit,
  /// command, matmul precision, date).
  std::vector<std::pair<std::string, std::string>> provenance;
};

struct Report {
  PolicyResult expert;
  /// The main condition, ranked by pooled W1 ascending; undefined W1 last (input order).
  std::vector<StrategyRow> policies;
  /// Rows of other conditions (audio latency sweep, weaker detector), in input order.
  std::vector<StrategyRow> conditions;
  /// prob_lower[i][j] = P(W1 of policies[i] < W1 of policies[j]) (eval/study.h).
  std::vector<std::vector<double>> prob_lower;
  bool paired = false;  // every main evaluation on the same start poses (same eval seed and count)
  int64_t bootstrap_replicates = 0;
  uint64_t bootstrap_seed = 0;
  std::vector<std::pair<std::string, std::string>> provenance;
  int64_t seeds_max() const;  // the most training seeds of any policy
};

/// Reads one file (through data::DatasetReader) into a row without W1: the expert's demonstrations
/// (kind "demos") or a policy's rollouts (kind "rollouts"); the other kind is an error.
PolicyResult read_policy_result(const std::string& path, bool expert);

/// Reads everything, checks that every eval's env matches the expert's, groups the evaluations by
/// (policy name, condition): several files of one group are its training seeds (a training seed
/// given twice in one group, or one group mixing strategies, is an error naming both files), computes
/// the per-seed and pooled statistics, the joint bootstrap and ranks.
Report build_report(const std::string& expert_path, const std::vector<std::string>& eval_paths,
                    const ReportOptions& options = {});

/// The outputs as text. Numbers are finite everywhere; undefined values are spelled out.
std::string report_markdown(const Report& report);
/// {"format": "ipress.wasserstein_report", "version": 2, "definitions": {...}, "provenance": {...},
///  "bootstrap": {replicates, seed, paired, method}, "expert": row,
///  "policies": [row + "rank", "w1_n" (pooled; null when undefined, then also "w1_note"),
///               "w1_ci95" ([lo, hi] | null), "w1_undefined_replicates", "seeds": [file row + w1_n],
///               "seed_success_rate": {mean, sd, n}, "seed_w1_n": {mean, sd, n}],
///  "pairwise": [{"a", "b", "p_a_lower"}] over the ranked policies, "conditions": [same rows]}
/// where a row is {name, strategy, condition, file(s), episodes, successes, success_rate,
/// success_ci95: [lo, hi], success_posterior_mean, pressed, protective_stops, timeouts,
/// peak_fz_n: {n, min, q1, median, q3, max, mean} | null, paper: {...} | null,
/// click_detector: {early_positive, detected, missed, latency_median_steps} | null}. Forces in N.
std::string report_json(const Report& report);
/// header policy,condition,training_seed,episode,peak_fz_n; expert first
std::string forces_csv(const Report& report);
/// A few lines for the terminal: one per row, the figure's labels ("name  SR 52% [37,67]  W=2.5 N").
std::string report_summary(const Report& report);

/// Writes report.md, report.json, forces.csv and forces.svg (and sweep.svg when there are
/// conditions with an audio latency: eval/sweep_plot.h) into out_dir (created if needed): all as
/// "<name>.tmp" first, renamed once all are complete. Throws ipress::Error naming the path
/// on I/O failure (and removes the temporary files).
void write_report(const Report& report, const std::string& out_dir);

}  // namespace ipress::eval
