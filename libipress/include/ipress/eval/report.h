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
// Errors (ipress::Error, naming the file): the reader's (not HDF5, not ipress, schema version,
// missing attributes), the wrong kind, no episodes, a non-finite peak force, an expert without any successful
// demonstration, an eval file whose cell configuration differs from the expert's (env member
// "cell", or the whole env if either lacks it; the message names both files and the differing keys). A policy with 0 successful rollouts is not an error: its W1 and force
// statistics are empty (std::nullopt) and the outputs say "W undefined (no successful rollouts)".
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ipress/data/summary.h"
#include "ipress/eval/metrics.h"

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

/// One row of the report: the expert or one evaluated policy.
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
};

struct Report {
  PolicyResult expert;
  std::vector<PolicyResult> policies;  // ranked by W1 ascending; undefined W1 last (input order)
};

/// Reads one file (through data::DatasetReader) into a row without W1: the expert's demonstrations
/// (kind "demos") or a policy's rollouts (kind "rollouts"); the other kind is an error.
PolicyResult read_policy_result(const std::string& path, bool expert);

/// Reads everything, checks that every eval's env matches the expert's, computes and ranks.
Report build_report(const std::string& expert_path, const std::vector<std::string>& eval_paths);

/// The outputs as text. Numbers are finite everywhere; undefined values are spelled out.
std::string report_markdown(const Report& report);
/// {"format": "ipress.wasserstein_report", "version": 1, "definitions": {...}, "expert": row,
///  "policies": [row + "rank", "w1_n" (null when undefined, then also "w1_note")]} where a row is
/// {name, strategy, file, episodes, successes, success_rate, success_ci95: [lo, hi],
///  success_posterior_mean, pressed, protective_stops, timeouts,
///  peak_fz_n: {n, min, q1, median, q3, max, mean} | null,
///  paper: {median_peak_fz_n, w1_n, success_rate} | null,
///  click_detector: {early_positive, detected, missed, latency_median_steps} | null (policies that
///  received the detector's predicted state)}. Forces in N.
std::string report_json(const Report& report);
std::string forces_csv(const Report& report);   // header policy,episode,peak_fz_n; expert first
/// A few lines for the terminal: one per row, the figure's labels ("name  SR 52% [37,67]  W=2.5 N").
std::string report_summary(const Report& report);

/// Writes report.md, report.json, forces.csv and forces.svg into out_dir (created if needed): all
/// four as "<name>.tmp" first, renamed once all are complete. Throws ipress::Error naming the path
/// on I/O failure (and removes the temporary files).
void write_report(const Report& report, const std::string& out_dir);

}  // namespace ipress::eval
