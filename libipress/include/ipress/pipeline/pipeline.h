#pragma once
// `ipress pipeline`: the whole experiment in one resumable run, calling the stages' library entry
// points in order into one run directory:
//   collect                  -> demos.h5                      (runs/collect.h)
//   pretrain-ast             -> ast_generic.safetensors       (ast/ast_pretrain.h; or import_hf)
//   finetune-ast             -> ast_click.safetensors         (ast/click_detector.h)
//   features generic | click -> features_{generic,click}.h5   (data/feature_cache.h; only when a
//                               strategy needs them)
//   train-policy <S>         -> policy_<S>.safetensors        (diffusion/train.h), every strategy
//   evaluate <S>             -> eval_<S>.h5                   (eval/rollouts.h), every strategy
//   wasserstein-report       -> report/{report.md,report.json,forces.csv,forces.svg} (eval/report.h)
// With seeds = N: train-policy and evaluate for every strategy at N training seeds
// (policy_<S>_s<k>.safetensors, eval_<S>_s<k>.h5 for k >= 2); with detector_draws = D also
// finetune-ast draw <d> (ast_click_d<d>.safetensors, d = 2..D). With the sweep: finetune-ast weak
// (ast_click_weak.safetensors), the sweep strategies' policies on it (policy_<S>_weak[_s<k>]) and
// their evaluations, and evaluations of the main policies at the sweep latencies (eval_<S>[_s<k>]_lat<L>.h5).
// Strategies: generic-embedding, deep-fusion-embedding, deep-fusion-logits, soft-sensor (+ vision-only,
// oracle with ablations), or an explicit list.
//
// Skip / resume / rebuild: every stage has a fingerprint = hash of its settings (the preset fields
// that shape its output, its seed) and of the content of its input files. After a stage completes,
// <out>/.pipeline/<stage>.json records the fingerprint ("done"). A stage is SKIPPED when its record
// says done with the current fingerprint, no stage it depends on ran in this invocation, and its
// outputs exist and validate (dataset schema; checkpoint loads, right task/strategy, AST hash of the
// features; eval file with its summary attributes; report files parse). Otherwise its old outputs
// are removed and it RUNS (collect, finetune-ast and train-policy resume their own partial work when
// the interrupted attempt had the same fingerprint). Every stage writes via temporary names, so
// killing the run at any moment and starting it again resumes it. The thread count is not part of
// any fingerprint (results are the same for the same thread count; a resumed run may use another).
// Per-stage seeds are derived from the run seed (runs::episode_seed(seed, stage number)).
//
// Parallel stages: with an executable (the CLI) and more than one thread, pretrain-ast (which reads
// no demonstration) runs as a child process with all threads beside collect; the two feature caches,
// then the trainings, then the evaluations run parallel_training at a time as `ipress features` /
// `train-policy` / `evaluate` child processes (the next one starting when one ends), the threads
// split evenly, their output in <output>.stdout.log; a group with a single stage to run runs it in
// this process with all threads.
// A child's result is the in-process one at its thread count (policies bitwise; evaluations do not
// depend on the thread count).
//
// run.json (written atomically at the end and after every stage): format "ipress.pipeline_run",
// version (2: preset holds each stage's Setting rows, base/option_table.h), ipress_version,
// preset, seed, seeds, detector_draws, sweep, threads, parallel_training, ablations, strategies, import_hf,
// stages [{name, status ran|skipped|failed, seconds, outputs}], total_seconds, report.
// `pipeline --config run.json` replays it (options_from_run_record).
// Errors: ipress::Error from the failing stage, prefixed with the stage name; run.json then says
// "failed" for it and earlier stages' outputs stay for the next attempt.
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/pipeline/preset.h"

namespace ipress::pipeline {

struct PipelineOptions {
  PipelinePreset preset = pipeline_preset("quick");
  std::string out;                      // run directory (created)
  bool ablations = false;               // + vision-only and oracle
  std::vector<std::string> strategies;  // empty: the four paper strategies (+ ablations)
  int threads = 0;                      // <= 0: all cores
  uint64_t seed = 0;
  /// Training seeds per policy (the multi-seed study): seed 1 is a single-seed run's (the same
  /// files and records), seed k > 1 is runs::episode_seed(seed 1, k - 1); every seed shares the
  /// demonstrations and ASTs and is evaluated on the same start poses.
  int seeds = 1;
  /// Click detectors fine-tuned (the detector's own seed is a training seed too): draw 1 is the
  /// single-run detector (ast_click.safetensors, the same files and records); draw d > 1 is
  /// finetune-ast with runs::episode_seed(draw 1's seed, d - 1) on the same demonstrations and
  /// generic AST (ast_click_d<d>.safetensors, features_click_d<d>.h5). Training seed k of every
  /// strategy that hears the detector (soft-sensor, the deep fusions) uses draw ((k - 1) mod N) + 1,
  /// so with detector_draws = seeds each seed reruns the whole learned stack below the policy
  /// except the generic AST; the others' policies are unchanged. (The sweep's weaker detector stays
  /// one, fine-tuned with draw 1's seed.)
  int detector_draws = 1;
  /// The sweep of issue #18: the sweep strategies' policies also evaluated at the preset's
  /// sweep_latencies_ms, and trained and evaluated with a weaker click detector (weak_finetune_epochs),
  /// each a condition of the report.
  bool sweep = false;
  std::string command_line;             // recorded in run.json and the report (provenance)
  bool progress = true;                 // stage progress bars on a terminal
  /// A Hugging Face AST safetensors file (e.g. the AudioSet-trained model the paper starts from):
  /// the pretrain-ast stage converts it (ast/ast_pretrain.h import_hf) instead of training.
  std::string import_hf;
  /// The ipress executable, for stages run as child processes; empty: every stage in this
  /// process, one after another (the library's callers). The CLI passes its own.
  std::string executable;
  /// Policies trained (and then evaluated) at once as child processes, the threads split evenly
  /// between them (0: one per thread). Training a small policy does not use a second core (bench/
  /// RESULTS.md, "Pipeline"), two trainings on one core each do. The results are those of
  /// train-policy with that thread count. 1, or no executable: one after another with all threads.
  int parallel_training = 0;
  /// An MPI launcher (e.g. "mpirun -np 4 --hostfile hosts"): the stages that split their work over
  /// ranks (collect, pretrain-ast, finetune-ast, features, train-policy, evaluate) run through it as
  /// child processes, one at a time, each rank with `threads` threads. Empty: none.
  std::string launcher;
  /// The matrix-product precision of the policies' stages (train-policy, evaluate): "highest" or
  /// "medium"; empty: the run's (kernels::matmul_precision()). The ASTs (pretrain-ast,
  /// finetune-ast) and their feature caches stay at the run's precision; evaluate's live AST runs
  /// at the policy's, in its process. Recorded in run.json and the report's provenance.
  std::string policy_precision;
};

/// The strategies run for these options, in order.
std::vector<std::string> pipeline_strategies(const PipelineOptions& options);

struct StageOutcome {
  std::string name;                  // "train-policy oracle"
  std::vector<std::string> outputs;  // paths
  std::string status;                // "ran" | "skipped" | "failed"
  std::string reason;                // why it ran ("no output", "inputs changed", ...)
  double seconds = 0;                // wall time of this invocation (0 for skipped)
};

struct PipelineSummary {
  std::vector<StageOutcome> stages;
  std::string report_dir;            // <out>/report
  std::string run_json;              // <out>/run.json
  double seconds = 0;
};

/// Runs (or resumes) the pipeline, printing a header per stage on stdout.
PipelineSummary run_pipeline(const PipelineOptions& options);

/// One stage of plan_pipeline: what a run would do with it and why, and the `ipress` command that
/// does its work (the arguments after the executable; a pipeline runs it in-process or, in a
/// group of parallel stages, as a child process) with the options that command receives.
struct PlannedStage {
  std::string name;
  std::string action;                // "skip" | "run" | "resume"
  std::string reason;                // why it runs ("" when skipped)
  std::vector<std::string> command;  // empty for the report
  std::vector<std::string> launcher; // the words before `ipress` (PipelineOptions::launcher)
  std::vector<std::string> process_options;  // between `ipress` and the command (--matmul-precision P)
  std::string options;               // JSON: what `ipress <command> --print-options` prints
};
/// What run_pipeline would do, without running, writing or removing anything (`--dry-run`).
std::vector<PlannedStage> plan_pipeline(const PipelineOptions& options);
/// A dry run as text: one line per stage (action, name, reason), each command beneath.
std::string format_plan(const std::vector<PlannedStage>& plan);

/// The options of a recorded run (`pipeline --config run.json`): run.json's preset (every stage's
/// settings), seed, seeds, sweep, ablations, strategies and import_hf. ipress::Error naming the
/// file for anything that is not such a record.
PipelineOptions options_from_run_record(const std::string& run_json);

/// What the runner reads of a stage's record (<out>/.pipeline/<stage key>.json): its state
/// ("started" while the stage runs, "done" once its outputs validated), the fingerprint of its
/// settings and inputs, and its settings (compact JSON, "" if absent). Never throws: a record that
/// is not JSON, not an object, or holds fields of other types reads as empty (the stage reruns).
struct StageRecord {
  std::string state, fingerprint, settings;
  std::string matmul_precision = "highest";  // what the stage ran at (records before it: highest)
};
StageRecord parse_stage_record(const std::string& text);

/// The end-of-run table: stage, status, wall time, output; and where the report is.
std::string format_summary(const PipelineSummary& summary);

}  // namespace ipress::pipeline
