#pragma once
// The resumable stage runner under `ipress pipeline` (pipeline internals: not installed).
//
// A run is a list of stages in order. Each stage names its outputs, its input files, the earlier
// stages it depends on and its settings (JSON); its fingerprint is a hash of the settings and of
// its inputs' content (plus the matmul precision when it is not float32's). A stage is skipped when
// <out>/.pipeline/<key>.json records it done with the current fingerprint, no stage in `after` ran
// in this invocation, and its outputs exist and validate; otherwise it runs, after its old outputs
// and partial files are removed, unless the record says an attempt with the same fingerprint was
// interrupted and can_resume() finds its partial work: then run(resume = true). Records are written
// atomically before ("started") and after ("done", with the inputs' hashes) each stage.
//
// plan() says, stage by stage, what run() would do and why, with each stage's command.
// Child slots: with an executable and parallel > 1, consecutive stages of one group that have
// a command run as child processes, `parallel` at a time, the threads split between them, each
// one's output in its child_log; outcomes are reported in stage order. A group with one stage to
// run runs it in this process with all threads. A stage marked beside_previous that does not
// depend on the stage before it starts as a child process, with all threads, while that one runs
// in this process (pipeline: pretrain-ast beside collect).
// Errors: the first failing stage's message, prefixed with its name; the stages not yet started
// stay for the next attempt.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "ipress/pipeline/pipeline.h"

namespace ipress::pipeline {

namespace fs = std::filesystem;
using json = nlohmann::json;

/// One stage of a run: what it makes from what, and how.
struct Stage {
  std::string name;                  // "train-policy oracle"
  std::string key;                   // file-name-safe record name
  std::vector<fs::path> outputs;     // files or directories; the first is the main one
  std::vector<fs::path> inputs;      // files whose content the outputs depend on
  std::vector<std::string> after;    // stages whose re-run makes this one stale
  json settings;                     // what shapes the output
  std::function<void(bool resume)> run;
  std::function<void()> validate;    // throws if the outputs are not a valid result
  std::function<bool()> can_resume;  // partial work of an interrupted attempt exists
  std::vector<fs::path> partial;     // removed when starting over (not resuming)
  // Optional: the same work as an `ipress` command line (arguments after the executable) for
  // `threads` threads, and the options it gives the subcommand (what its --print-options prints;
  // run() passes the in-process call the same). Consecutive stages of one group (none needing
  // another's output) may run at once as child processes (RunnerOptions::parallel); their output
  // goes to child_log.
  std::function<std::vector<std::string>(bool resume, int threads)> command;
  std::function<json(bool resume, int threads)> options;
  std::string group;
  fs::path child_log;
  /// The matrix-product precision this stage runs at ("highest" | "medium"); empty: the process's
  /// (kernels::matmul_precision()). In this process the stage runs under a MatmulPrecisionScope;
  /// as a child, `--matmul-precision P` goes before its subcommand. Part of the fingerprint.
  std::string matmul_precision;
  /// May run beside the stage before it, which it must not depend on (not in `after`): when that
  /// one runs in this process and this one has a command, this one starts at once as a child
  /// process with all threads (the thread count it has alone), and the run goes on when both
  /// have finished. Needs child slots (RunnerOptions::parallel > 1, no launcher).
  bool beside_previous = false;
};

struct RunnerOptions {
  std::string out;         // the run directory; records in <out>/.pipeline
  int threads = 1;         // all the run may use
  std::string executable;  // for child processes; empty: every stage in this process
  int parallel = 0;        // child slots (0: one per thread)
  /// A launcher's words (e.g. {"mpirun", "-np", "4", "--hostfile", "H"}): every stage with a
  /// command then runs as `launcher... executable args...`, one launched stage at a time, each
  /// rank with `threads` threads; empty: none.
  std::vector<std::string> launcher;
};

/// A launcher command line split into words as a POSIX shell would without expansions: blanks
/// separate words, '...' and "..." quote (\ escapes inside "..." and outside quotes). An
/// unterminated quote is an ipress::Error.
std::vector<std::string> split_command_words(const std::string& text);

class Runner {
 public:
  explicit Runner(RunnerOptions options);
  void add(Stage stage);
  /// Runs or skips every stage in order; on_progress sees the summary after each stage.
  PipelineSummary run(const std::function<void(const PipelineSummary&)>& on_progress);
  /// What run() would do, without running, writing or removing anything.
  std::vector<PlannedStage> plan();
  /// p relative to the run directory (as records and run.json store paths).
  std::string rel(const fs::path& p) const;

 private:
  struct Pending;     // a stage about to run
  struct Invocation;  // what one run() has done so far
  /// Prints the stage's header; false if it is up to date (skipped), else readies it in *pending.
  bool prepare(Invocation& inv, size_t index, Pending* pending);
  /// Validates a stage that ran and writes its completion record; false if it failed.
  bool finish(Invocation& inv, Pending& pending, double seconds);
  [[noreturn]] void fail(const Pending& pending) const;
  /// A stage stopped on request: recorded as "stopped", then Interrupted (the record stays
  /// "started", so the next run resumes the stage).
  [[noreturn]] void stopped(Invocation& inv, Pending& pending, const std::string& why);
  void run_here(Invocation& inv, Pending& pending);
  /// Whether stage `next` starts beside stage `current` (Stage::beside_previous).
  bool runs_beside(size_t current, size_t next) const;
  /// `here` in this process and `child` as a child process at once; both finish in stage order.
  void run_beside(Invocation& inv, Pending& here, Pending& child);
  /// The child slots a group gets when `todo` of its stages run.
  int slots(size_t todo) const;
  /// A group's stages as child processes, `slots` at a time.
  void run_children(Invocation& inv, std::vector<Pending>& todo, int slots);
  std::string content_hash(const fs::path& p);
  std::string fingerprint(const Stage& s);
  /// The words between the executable and the stage's command (`--matmul-precision P`).
  static std::vector<std::string> process_words(const Stage& s);
  /// A child process's arguments after the executable: process_words, then the stage's command.
  static std::vector<std::string> child_args(const Stage& s, bool resume, int threads);
  static StageRecord read_record(const fs::path& p);
  /// "" when the stage can be skipped, else why it must run.
  std::string up_to_date(const Stage& s, const StageRecord& rec, const std::string& fp, const std::set<std::string>& ran);

  RunnerOptions o_;
  int threads_;
  fs::path dir_, records_;
  std::vector<Stage> stages_;
  std::map<std::string, std::string> hashes_;
};

/// A stage's record file name: its name with spaces as underscores ("train-policy_oracle_s2").
std::string stage_key(const std::string& name);
/// What changed between a record's settings (compact JSON) and the current ones, e.g.
/// "train_policy.lr 0.001 -> 0.0003" (at most three differences, then "...").
std::string settings_change(const std::string& recorded, const json& current);
/// Runs `executable args...` with stdout and stderr appended to log; returns its exit status
/// (128 + signal when killed). Thread-safe.
int run_child(const std::string& executable, const std::vector<std::string>& args, const fs::path& log,
              const std::vector<std::string>& launcher = {});
/// Sends sig to every child process run_child is waiting for.
void signal_children(int sig);
/// The time now as "2026-12-24T03:07:20Z".
std::string utc_now();

}  // namespace ipress::pipeline
