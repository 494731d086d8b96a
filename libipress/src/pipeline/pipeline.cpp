#include "ipress/pipeline/pipeline.h"


#include <algorithm>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include "ipress/ast/ast_pretrain.h"
#include "ipress/ast/click_detector.h"
#include "ipress/ast/features.h"
#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"
#include "ipress/base/output_lock.h"
#include "ipress/base/progress.h"
#include "ipress/base/version.h"
#include "ipress/data/dataset.h"
#include "ipress/data/episode_store.h"
#include "ipress/data/feature_cache.h"
#include "ipress/diffusion/ast_features.h"
#include "ipress/diffusion/policy.h"
#include "ipress/diffusion/train.h"
#include "ipress/eval/report.h"
#include "ipress/eval/rollouts.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"
#include "ipress/pipeline/runner.h"
#include "ipress/runs/collect.h"

namespace ipress::pipeline {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

void require(bool ok, const std::string& what) {
  if (!ok) throw Error(what);
}

void validate_report_dir(const fs::path& dir, size_t rows) {
  for (const char* f : {"report.md", "report.json", "forces.csv", "forces.svg"})
    require(fs::is_regular_file(dir / f) && fs::file_size(dir / f) > 0, (dir / f).string() + ": missing or empty");
  std::ifstream f(dir / "report.json");
  const json j = json::parse(f);
  require(j.value("format", "") == "ipress.wasserstein_report", (dir / "report.json").string() + ": not a report");
  const size_t n = j.value("policies", json::array()).size() + j.value("conditions", json::array()).size();
  require(j.value("version", 0) == 2, (dir / "report.json").string() + ": an older report format");
  require(n == rows, (dir / "report.json").string() + ": " + std::to_string(n) + " rows, expected " + std::to_string(rows));
}

void validate_eval_file(const fs::path& path, const std::string& strategy, int64_t rollouts) {
  data::DatasetReader r(path.string());
  require(r.info().kind == data::EpisodeKind::Rollouts, path.string() + ": not a rollouts file");
  require(static_cast<int64_t>(r.episodes().size()) == rollouts,
          path.string() + ": " + std::to_string(r.episodes().size()) + " rollouts, expected " + std::to_string(rollouts));
  const data::h5::Group d = r.file().open_group("data");
  for (const char* a : {"success_rate", "successes", "success_ci95_lower", "success_ci95_upper", "rollouts"})
    require(d.has_attr(a), path.string() + ": no summary attribute /data " + a);
  require(d.has_attr("strategy") && d.attr_string("strategy") == strategy,
          path.string() + ": not an evaluation of the " + strategy + " policy");
}

}  // namespace

std::vector<std::string> pipeline_strategies(const PipelineOptions& o) {
  if (!o.strategies.empty()) {
    for (const auto& s : o.strategies) diffusion::parse_strategy(s);  // throws listing the names
    return o.strategies;
  }
  std::vector<std::string> s = {"generic-embedding", "deep-fusion-embedding", "deep-fusion-logits", "soft-sensor"};
  if (o.ablations) {
    s.push_back("vision-only");
    s.push_back("oracle");
  }
  return s;
}

namespace {

// What each strategy hears: the AST it is bound to and the feature cache it trains on (the weaker
// detector's for the sweep's weak-detector policies).
struct Hearing {
  fs::path ast, cache;
  std::string ast_stage, cache_stage;
};

// One policy of the run: a strategy at one training seed, with the main or the weak detector.
struct Policy {
  std::string strategy, label;  // label: stage-name suffix ("oracle", "oracle seed 2", "soft-sensor weak")
  diffusion::Strategy strat;
  int seed_index;
  bool weak;
  uint64_t seed;
  fs::path file;
  Hearing hear;
};

void check_options(const PipelineOptions& o) {
  if (o.out.empty()) throw Error("pipeline: --out DIR is required");
  const PipelinePreset& p = o.preset;
  if (p.collect.episodes < 2) throw Error("pipeline: --episodes must be >= 2 (train and valid split), got " + std::to_string(p.collect.episodes));
  if (p.evaluate.rollouts < 1) throw Error("pipeline: --rollouts must be >= 1, got " + std::to_string(p.evaluate.rollouts));
  if (p.train.steps < 1) throw Error("pipeline: --policy-steps must be >= 1, got " + std::to_string(p.train.steps));
  if (p.train.batch_size < 1) throw Error("pipeline: --policy-batch must be >= 1, got " + std::to_string(p.train.batch_size));
  if (o.parallel_training < 0)
    throw Error("pipeline: --parallel-training must be >= 0 (0: one per thread), got " + std::to_string(o.parallel_training));
  if (o.seeds < 1) throw Error("pipeline: --seeds must be >= 1, got " + std::to_string(o.seeds));
  if (o.detector_draws < 1 || o.detector_draws > o.seeds)
    throw Error("pipeline: --detector-draws must be from 1 to --seeds (" + std::to_string(o.seeds) + "), got " +
                std::to_string(o.detector_draws));
  if (p.sweep.weak_finetune_epochs < 0)
    throw Error("pipeline: --weak-detector-epochs must be >= 0 (0: no weaker detector), got " +
                std::to_string(p.sweep.weak_finetune_epochs));
  pipeline_strategies(o);  // throws listing the names
  if (o.sweep)
    for (const auto& sname : p.sweep.strategies) diffusion::parse_strategy(sname);  // throws listing the names
  if (!o.policy_precision.empty()) {
    try {
      kernels::parse_matmul_precision(o.policy_precision);
    } catch (const Error&) {
      throw Error("pipeline: --policy-precision must be highest or medium, got '" + o.policy_precision + "'");
    }
  }
  if (!o.import_hf.empty() && !fs::is_regular_file(o.import_hf))
    throw Error(o.import_hf + ": Hugging Face AST file not found");
}

// One run of the experiment: its files, and its stages added to the runner in order (the stages'
// functions read the members; the experiment outlives the runner's run).
class Experiment {
 public:
  explicit Experiment(const PipelineOptions& o)
      : o(o), p(o.preset), seeds(o.seeds), strategies(pipeline_strategies(o)),
        threads(o.threads > 0 ? o.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()))),
        dir(o.out), runner(runner_options(o, threads)), preset_json(p.to_json()) {
    if (o.sweep)
      for (const auto& n : strategies)
        if (std::count(p.sweep.strategies.begin(), p.sweep.strategies.end(), n)) sweep_strategies.push_back(n);
    need_generic_feats = needs_features(strategies, "generic");
    need_click_feats = needs_features(strategies, "click");
    // finetune-ast's final evaluation runs the detector over every window already (unless balanced
    // sampling evaluates a sample), so it writes the click feature cache too: no features stage.
    finetune_writes_click_feats = need_click_feats && p.finetune.negatives_per_positive == 0;
    weak_detector = !sweep_strategies.empty() && p.sweep.weak_finetune_epochs > 0;
    weak_needs_feats = weak_detector && needs_features(sweep_strategies, "click");
    weak_condition = "weaker click detector (" + std::to_string(p.sweep.weak_finetune_epochs) +
                     (p.sweep.weak_finetune_epochs == 1 ? " fine-tuning epoch)" : " fine-tuning epochs)");
  }

  void print_header() const {
    std::string list;
    for (const auto& x : strategies) list += (list.empty() ? "" : ", ") + x;
    std::printf("pipeline: preset %s -> %s (seed %llu, %d threads)\n%s  policies      %s\n", p.name.c_str(),
                o.out.c_str(), static_cast<unsigned long long>(o.seed), threads, p.describe().c_str(), list.c_str());
    if (!o.import_hf.empty()) std::printf("  (pretrain-ast imports %s instead of training)\n", o.import_hf.c_str());
    std::printf("  precision     %s\n", precision_text().c_str());
    std::fflush(stdout);
  }

  /// Every stage, in the order they run.
  void add_stages() {
    add_collect();
    add_pretrain();
    // The click detector; with the sweep also a weaker one (fewer epochs, same seed and data), which
    // writes its own feature cache when deep fusion needs it.
    for (int d = 0; d < draws; ++d)
      add_finetune(draw_stage("finetune-ast", d), click_draw(d), feats_click_draw(d), p.finetune.epochs,
                   finetune_writes_click_feats, detector_seed(d));
    if (weak_detector)
      add_finetune("finetune-ast weak", click_weak, feats_click_weak, p.sweep.weak_finetune_epochs,
                   weak_needs_feats && p.finetune.negatives_per_positive == 0, detector_seed(0));
    if (need_generic_feats) add_features("generic", generic, feats_generic, "pretrain-ast");
    if (need_click_feats && !finetune_writes_click_feats)
      for (int d = 0; d < draws; ++d)
        add_features(draw_stage("click", d), click_draw(d), feats_click_draw(d), draw_stage("finetune-ast", d));
    if (weak_needs_feats && p.finetune.negatives_per_positive != 0)
      add_features("click-weak", click_weak, feats_click_weak, "finetune-ast weak");
    // The policies: every strategy at every training seed, then (sweep) the weak detector's. Seed
    // index 0 keeps the names and seed of a single-seed run, so such a run is seed 1 of a study.
    for (int k = 0; k < seeds; ++k)
      for (const std::string& name : strategies) add_policy(name, k, false);
    if (weak_detector)
      for (int k = 0; k < seeds; ++k)
        for (const std::string& name : sweep_strategies) add_policy(name, k, true);
    // Every policy's training first (consecutive, so they can run at once), then every evaluation.
    for (const Policy& q : policies) add_training(q);
    add_evaluations();
    add_report();
  }

  std::vector<PlannedStage> plan() { return runner.plan(); }

  PipelineSummary run() {
    started = utc_now();
    PipelineSummary summary = runner.run([this](const PipelineSummary& s) { write_run_json(s); });
    write_run_json(summary);
    return summary;
  }

 private:
  static RunnerOptions runner_options(const PipelineOptions& o, int threads) {
    RunnerOptions ro;
    ro.out = o.out;
    ro.threads = threads;
    ro.executable = o.executable;
    ro.parallel = o.parallel_training;
    ro.launcher = split_command_words(o.launcher);
    if (!ro.launcher.empty() && ro.executable.empty())
      throw Error("pipeline: --launcher runs stages as child processes, which needs the ipress executable");
    return ro;
  }
  uint64_t seed_of(int64_t stage) const { return runs::episode_seed(o.seed, stage); }
  // Click detector draw d >= 1 (0 is the run's detector): its fine-tuning seed, files and stage names.
  uint64_t detector_seed(int d) const { return d == 0 ? seed_of(3) : runs::episode_seed(seed_of(3), d); }
  fs::path click_draw(int d) const { return d == 0 ? click : dir / ("ast_click_d" + std::to_string(d + 1) + ".safetensors"); }
  fs::path feats_click_draw(int d) const {
    return d == 0 ? feats_click : dir / ("features_click_d" + std::to_string(d + 1) + ".h5");
  }
  static std::string draw_stage(const std::string& base, int d) {
    return d == 0 ? base : base + " draw " + std::to_string(d + 1);
  }
  // A feature cache is a stage's valid output when it was made from this AST over these demos.
  void validate_cache(const fs::path& cache, const fs::path& ast) const {
    require(data::feature_cache_valid(cache.string(), data::file_content_hash(ast.string()),
                                      data::DatasetReader(demos.string())),
            cache.string() + ": not a feature cache of " + ast.string() + " over " + demos.string() + "'s episodes");
  }
  // The run's matrix-product precision, and the policies' where they have their own.
  std::string precision_text() const {
    const std::string run = kernels::to_string(kernels::matmul_precision());
    if (o.policy_precision.empty() || o.policy_precision == run) return run;
    return run + " (the policies' training and evaluation: " + o.policy_precision + ")";
  }
  // What the report says made it.
  std::vector<std::pair<std::string, std::string>> provenance() const {
    return {{"ipress", version_string() + ", commit " + build_commit()},
            {"command", o.command_line.empty() ? std::string("(library call)") : o.command_line},
            {"matmul precision", precision_text()},
            {"conv algorithm", kernels::to_string(kernels::conv_algorithm())},
            {"preset", p.name + ", run seed " + std::to_string(o.seed) + ", " + std::to_string(seeds) + " training seed" +
                           (seeds == 1 ? "" : "s") + " per policy" +
                           (draws == 1 ? std::string()
                                       : ", " + std::to_string(draws) + " click-detector draws (training seed k on draw " +
                                             "(k - 1) mod " + std::to_string(draws) + " + 1)")},
            {"made", utc_now()}};
  }

  // A stage's command and options from the function that makes its options (resume, threads):
  // the in-process call, a child process and a dry run all take them from there.
  template <class Options>
  static void give_command(Stage& s, const OptionTable<Options>& table,
                           std::function<Options(bool resume, int threads)> make) {
    s.command = [&table, make](bool resume, int t) {
      std::vector<std::string> a = {table.command()};
      const std::vector<std::string> rest = table.to_argv(make(resume, t));
      a.insert(a.end(), rest.begin(), rest.end());
      return a;
    };
    s.options = [&table, make](bool resume, int t) { return table.to_json(make(resume, t), OptionScope::Full); };
    // a child process's output (run in a group, or through --launcher) beside the stage's output
    if (s.child_log.empty() && !s.outputs.empty()) {
      s.child_log = s.outputs.front().string() + ".stdout.log";
      s.partial.push_back(s.child_log);
    }
  }

  void add_collect() {
    Stage s;
    s.name = s.key = "collect";
    s.outputs = {demos};
    s.partial = {demos.string() + ".parts"};
    std::function<runs::CollectOptions(bool, int)> make = [this](bool resume, int t) {
      runs::CollectOptions c = p.collect;
      c.out = demos.string();
      c.seed = seed_of(1);
      c.threads = t;
      c.resume = resume;
      c.overwrite = !resume;
      c.progress = o.progress;
      return c;
    };
    s.settings = {{"collect", runs::collect_options().to_json(make(false, threads))}, {"seed", seed_of(1)}};
    s.can_resume = [this] { return fs::exists(demos.string() + ".parts"); };
    s.run = [this, make](bool resume) {
      const runs::CollectSummary r = runs::collect(make(resume, threads));
      std::printf("   %lld episodes (%lld resumed), %lld successful, %lld steps\n", static_cast<long long>(r.episodes),
                  static_cast<long long>(r.resumed), static_cast<long long>(r.successes), static_cast<long long>(r.steps));
    };
    give_command(s, runs::collect_options(), make);
    s.validate = [this] { data::validate_dataset(demos.string()); };
    runner.add(std::move(s));
  }

  void add_pretrain() {
    Stage s;
    s.name = s.key = "pretrain-ast";
    s.outputs = {generic};
    // It reads no demonstration (its corpus is synthesised): it runs beside collect, with all
    // threads as when alone (the same checkpoint).
    s.beside_previous = true;
    std::function<ast::PretrainOptions(bool, int)> make = [this](bool, int t) {
      ast::PretrainOptions a = p.pretrain;
      a.out = generic.string();
      a.report = (dir / "ast_generic.json").string();
      a.threads = t;
      a.seed = seed_of(2);
      a.quiet = !o.progress;
      a.import_hf = o.import_hf;
      return a;
    };
    s.settings = {{"pretrain_ast", ast::pretrain_options().to_json(make(false, threads))}, {"seed", seed_of(2)}};
    if (!o.import_hf.empty()) {
      s.settings = {{"import_hf", fs::path(o.import_hf).filename().string()}, {"preset", p.pretrain.preset}};
      s.inputs = {fs::path(o.import_hf)};
    }
    s.run = [this, make](bool) {
      const ast::PretrainReport r = ast::pretrain_ast(make(false, threads));
      std::printf("   held-out accuracy %.3f on %zu classes%s\n", r.accuracy, r.classes.size(),
                  r.mixture_clips > 0 ? (", mixture mAP " + std::to_string(r.mixture_map).substr(0, 5)).c_str() : "");
    };
    give_command(s, ast::pretrain_options(), make);
    s.validate = [this] {
      const ast::AstCheckpoint c = ast::load_ast_checkpoint(generic.string());
      require(c.task == "generic", generic.string() + ": task '" + c.task + "', expected 'generic'");
    };
    runner.add(std::move(s));
  }

  void add_finetune(const std::string& name, const fs::path& out, const fs::path& feats, int epochs, bool write_feats,
                    uint64_t seed) {
    Stage s;
    s.name = name;
    s.key = stage_key(name);
    s.outputs = {out};
    if (write_feats) s.outputs.push_back(feats);
    s.inputs = {demos, generic};
    s.after = {"collect", "pretrain-ast"};
    const fs::path report = fs::path(out).replace_extension(".json");
    std::function<ast::FinetuneOptions(bool, int)> make = [this, out, feats, epochs, write_feats, report, seed](
                                                              bool resume, int t) {
      ast::FinetuneOptions f = p.finetune;
      f.data = demos.string();
      f.init = generic.string();
      f.out = out.string();
      f.report = report.string();
      f.epochs = epochs;  // the preset's for the detector itself, fewer for the sweep's weaker one
      f.threads = t;
      f.resume = resume;
      if (write_feats) f.features_out = feats.string();
      f.seed = seed;
      f.quiet = !o.progress;
      return f;
    };
    s.settings = {{"finetune_ast", ast::finetune_options().to_json(make(false, threads))}, {"seed", seed}};
    s.can_resume = [out] { return fs::exists(out); };
    s.run = [this, make](bool resume) {
      const ast::FinetuneReport r = ast::finetune_ast(make(resume, threads));
      std::printf("   click detector valid F1 %.3f, FN rate %.3f (%lld windows)\n", r.valid.f1, r.valid.fn_rate,
                  static_cast<long long>(r.valid.n));
    };
    give_command(s, ast::finetune_options(), make);
    s.validate = [this, out, feats, write_feats] {
      const ast::AstCheckpoint c = ast::load_ast_checkpoint(out.string());
      require(c.task == "click" && c.model->config().num_classes == 1,
              out.string() + ": not a one-logit click detector (task '" + c.task + "')");
      if (write_feats) validate_cache(feats, out);
    };
    runner.add(std::move(s));
  }

  void add_features(const std::string& which, const fs::path& ast, const fs::path& out, const std::string& ast_stage) {
    Stage s;
    s.name = "features " + which;
    s.key = stage_key(s.name);  // features_generic, features_click, features_click_draw_2
    s.outputs = {out};
    s.inputs = {demos, ast};
    s.after = {"collect", ast_stage};
    std::function<ast::FeatureCacheOptions(bool, int)> make = [this, ast, out](bool, int t) {
      ast::FeatureCacheOptions f;
      f.data = demos.string();
      f.ast = ast.string();
      f.out = out.string();
      f.threads = t;
      f.force = true;
      f.quiet = !o.progress;
      return f;
    };
    s.settings = ast::feature_cache_options().to_json(make(false, threads));
    s.run = [this, make](bool) { ast::ensure_feature_cache(make(false, threads)); };
    // The same cache as `ipress features` (the two caches need each other's AST neither).
    give_command(s, ast::feature_cache_options(), make);
    s.group = "features";
    s.child_log = out.string() + ".stdout.log";
    s.partial.push_back(s.child_log);
    s.validate = [this, ast, out] { validate_cache(out, ast); };
    runner.add(std::move(s));
  }

  // From the strategy's meaning (diffusion/ast_features.h: the AST task it needs, whether it reads
  // cached features): the generic AST for task "generic", the click detector (the weak one for the
  // sweep's weak policies) for "click"; finetune-ast writes the click caches itself unless
  // balanced sampling leaves that to a features stage.
  Hearing hearing(diffusion::Strategy strat, bool weak, int draw) const {
    Hearing h;
    const std::string task = diffusion::required_ast_task(strat);
    const bool feats = diffusion::strategy_uses_features(strat);
    const bool finetune_writes = p.finetune.negatives_per_positive == 0;
    if (task == "generic") {
      h = {generic, feats ? feats_generic : fs::path(), "pretrain-ast", feats ? "features generic" : ""};
    } else if (task == "click") {
      h.ast = weak ? click_weak : click_draw(draw);
      h.ast_stage = weak ? "finetune-ast weak" : draw_stage("finetune-ast", draw);
      if (feats) {
        h.cache = weak ? feats_click_weak : feats_click_draw(draw);
        h.cache_stage = finetune_writes ? h.ast_stage : weak ? "features click-weak" : draw_stage("features click", draw);
      }
    }
    return h;
  }
  // Whether a strategy of the run needs cached features of the AST of this task.
  bool needs_features(const std::vector<std::string>& names, const std::string& task) const {
    for (const auto& n : names) {
      const diffusion::Strategy s = diffusion::parse_strategy(n);
      if (diffusion::required_ast_task(s) == task && diffusion::strategy_uses_features(s)) return true;
    }
    return false;
  }

  void add_policy(const std::string& name, int k, bool weak) {
    Policy q;
    q.strategy = name;
    q.strat = diffusion::parse_strategy(name);
    q.seed_index = k;
    q.weak = weak;
    const uint64_t first = seed_of(10 + static_cast<int64_t>(q.strat));  // the same whatever else runs
    q.seed = k == 0 ? first : runs::episode_seed(first, k);
    const std::string suffix = std::string(weak ? "_weak" : "") + (k == 0 ? "" : "_s" + std::to_string(k + 1));
    q.file = dir / ("policy_" + name + suffix + ".safetensors");
    q.label = name + (weak ? " weak" : "") + (k == 0 ? "" : " seed " + std::to_string(k + 1));
    q.hear = hearing(q.strat, weak, weak ? 0 : k % draws);  // the sweep's weak detector is one
    policies.push_back(q);
  }

  void add_training(const Policy& q) {
    const diffusion::Strategy strat = q.strat;
    const fs::path policy = q.file;
    const fs::path ast = q.hear.ast, cache = q.hear.cache;
    Stage s;
    s.name = "train-policy " + q.label;
    s.key = stage_key(s.name);
    s.outputs = {policy};
    s.inputs = {demos};
    s.after = {"collect"};
    if (!ast.empty()) s.inputs.push_back(ast), s.after.push_back(q.hear.ast_stage);
    if (!q.hear.cache_stage.empty() && q.hear.cache_stage != q.hear.ast_stage) s.after.push_back(q.hear.cache_stage);
    const std::string train_state = policy.string() + ".train.safetensors";
    s.partial = {train_state, policy.string() + ".ema-a.safetensors", policy.string() + ".ema-b.safetensors",
                 policy.string() + ".ema-partial.safetensors", policy.string() + ".log.jsonl",
                 policy.string() + ".loss.svg"};
    s.can_resume = [train_state] { return fs::exists(train_state); };
    const int64_t steps = p.train.steps;
    const int64_t checkpoint_every = steps >= 200 ? std::max<int64_t>(100, steps / 10) : 0;
    const uint64_t seed = q.seed;
    std::function<diffusion::TrainOptions(bool, int)> make = [this, strat, policy, ast, cache, seed,
                                                              checkpoint_every](bool resume, int t) {
      diffusion::TrainOptions x = p.train;
      x.data_path = demos.string();
      x.out_path = policy.string();
      x.strategy = strat;
      x.threads = t;
      x.resume = resume;
      x.seed = seed;
      x.checkpoint_every = checkpoint_every;
      x.ast_checkpoint = ast.string();
      x.feature_cache = cache.string();
      // The pooling is an input of the embedding strategies only: the others' records stay as they were.
      if (diffusion::ast_feature_kind(strat) != diffusion::AstFeatureKind::Embedding) x.ast_pooling = nn::AstPooling::Cls;
      x.progress = o.progress ? ProgressBar::Mode::Auto : ProgressBar::Mode::Quiet;
      return x;
    };
    s.settings = {{"train_policy", diffusion::train_options().to_json(make(false, threads))},
                  {"strategy", q.strategy},
                  {"seed", seed}};
    s.run = [this, make](bool resume) {
      const diffusion::TrainResult r = diffusion::train_policy_with_ast(make(resume, threads));
      std::printf("   %lld steps, loss %.4g -> %.4g%s\n", static_cast<long long>(r.steps_done), r.first_loss,
                  r.last_loss, r.val_loss >= 0 ? (", valid " + std::to_string(r.val_loss)).c_str() : "");
    };
    // The same training as `ipress train-policy` (child process when trainings run at once).
    give_command(s, diffusion::train_options(), make);
    s.child_log = policy.string() + ".stdout.log";
    s.partial.push_back(s.child_log);
    s.group = "train-policy";
    s.matmul_precision = o.policy_precision;
    s.validate = [strat, policy, cache] {
      const auto pol = diffusion::load_policy(policy.string());
      require(pol->config().strategy == strat, policy.string() + ": strategy " +
                                                   diffusion::strategy_name(pol->config().strategy) + ", expected " +
                                                   diffusion::strategy_name(strat));
      if (!cache.empty())
        require(pol->config().feature_hash == data::FeatureCache(cache.string()).ast_hash(),
                policy.string() + ": trained on features of another AST than " + cache.string() + "'s");
    };
    runner.add(std::move(s));
  }

  void add_evaluation(const Policy& q, double latency_ms, const std::string& condition) {
    const std::string name = q.strategy;
    const fs::path policy = q.file;
    std::string suffix = policy.stem().string().substr(std::string("policy_").size());
    const bool other_latency = latency_ms != p.evaluate.audio_latency_ms;
    const std::string lat = option_detail::number_text(latency_ms);
    if (other_latency) suffix += "_lat" + lat;
    const fs::path eval_file = dir / ("eval_" + suffix + ".h5");
    const fs::path ast = q.hear.ast;
    Stage s;
    s.name = "evaluate " + q.label + (other_latency ? " at " + lat + " ms" : "");
    s.key = stage_key(s.name);
    s.outputs = {eval_file};
    s.inputs = {policy};
    s.after = {"train-policy " + q.label};
    if (!ast.empty()) s.inputs.push_back(ast), s.after.push_back(q.hear.ast_stage);
    const uint64_t seed = seed_of(100);  // the same start poses for every policy
    std::function<eval::EvaluateOptions(bool, int)> make = [this, name, policy, eval_file, ast, seed, latency_ms,
                                                            condition](bool resume, int t) {
      eval::EvaluateOptions e = p.evaluate;
      e.policy_path = policy.string();
      e.ast_path = ast.string();
      e.out = eval_file.string();
      e.seed = seed;
      e.threads = t;
      e.overwrite = true;
      e.resume = resume;
      e.progress = o.progress;
      e.cell.button_type = p.collect.button_type;  // the demonstrations' cell
      e.policy_name = name;
      e.condition = condition;
      e.audio_latency_ms = latency_ms;
      return e;
    };
    s.settings = {{"evaluate", eval::evaluate_options().to_json(make(false, threads))},
                  {"button_type", p.collect.button_type},
                  {"seed", seed}};
    if (!condition.empty()) s.settings["condition"] = condition;
    // Finished rollouts of a killed attempt are kept (data/episode_store.h) and reused.
    s.partial = {data::EpisodeStore::parts_dir(eval_file.string())};
    s.can_resume = [eval_file] { return fs::exists(data::EpisodeStore::parts_dir(eval_file.string())); };
    s.run = [this, name, make](bool resume) {
      const eval::EvaluationSummary r = eval::evaluate(make(resume, threads));
      std::printf("   %s\n", eval::format_summary(name, r).c_str());
    };
    // The same evaluation as `ipress evaluate` (its results do not depend on the thread count).
    give_command(s, eval::evaluate_options(), make);
    s.child_log = eval_file.string() + ".stdout.log";
    s.partial.push_back(s.child_log);
    s.group = "evaluate";
    s.matmul_precision = o.policy_precision;
    const int64_t rollouts = p.evaluate.rollouts;
    s.validate = [eval_file, name, rollouts] { validate_eval_file(eval_file, name, rollouts); };
    eval_stages.push_back(s.name);
    runner.add(std::move(s));
    eval_files.push_back(eval_file.string());
  }

  // Evaluations: every policy at the preset's latency on the same start poses; with the sweep, the
  // sweep strategies' main policies also at the sweep's latencies (a condition each), and the weak
  // detector's policies (condition "weaker click detector ...").
  void add_evaluations() {
    for (const Policy& q : policies)
      if (!q.weak) add_evaluation(q, p.evaluate.audio_latency_ms, "");
    for (const std::string& name : strategies) report_rows.insert(name);
    if (!o.sweep) return;
    for (double lat : p.sweep.latencies_ms) {
      if (lat == p.evaluate.audio_latency_ms) continue;
      char c[64];
      std::snprintf(c, sizeof c, "audio latency %g ms", lat);
      for (const Policy& q : policies)
        if (!q.weak && std::count(sweep_strategies.begin(), sweep_strategies.end(), q.strategy) && !q.hear.ast.empty()) {
          add_evaluation(q, lat, c);
          report_rows.insert(q.strategy + "|" + c);
        }
    }
    for (const Policy& q : policies)
      if (q.weak) {
        add_evaluation(q, p.evaluate.audio_latency_ms, weak_condition);
        report_rows.insert(q.strategy + "|" + weak_condition);
      }
  }

  void add_report() {
    Stage s;
    s.name = s.key = "wasserstein-report";
    s.outputs = {report_dir};
    s.inputs = {demos};
    s.after = {"collect"};
    for (const auto& e : eval_files) s.inputs.push_back(e);
    s.after.insert(s.after.end(), eval_stages.begin(), eval_stages.end());
    s.settings = json::object();
    s.run = [&](bool) {
      eval::ReportOptions ro;
      ro.provenance = provenance();
      const eval::Report r = eval::build_report(demos.string(), eval_files, ro);
      eval::write_report(r, report_dir.string());
      std::printf("%s", eval::report_summary(r).c_str());
    };
    const size_t rows = report_rows.size();
    s.validate = [this, rows] { validate_report_dir(report_dir, rows); };
    runner.add(std::move(s));
  }

  void write_run_json(const PipelineSummary& sum) {
    json j;
    j["format"] = "ipress.pipeline_run";
    j["version"] = 2;
    j["ipress_version"] = version_string();
    j["started_utc"] = started;
    j["updated_utc"] = utc_now();
    j["preset"] = preset_json;
    j["seed"] = o.seed;
    j["seeds"] = seeds;
    j["detector_draws"] = draws;
    j["sweep"] = o.sweep;
    j["commit"] = build_commit();
    j["command"] = o.command_line;
    j["threads"] = threads;
    j["parallel_training"] = o.parallel_training;
    if (!o.launcher.empty()) j["launcher"] = o.launcher;
    j["import_hf"] = o.import_hf;
    j["matmul_precision"] = kernels::to_string(kernels::matmul_precision());
    if (!o.policy_precision.empty()) j["policy_precision"] = o.policy_precision;  // else the run's
    j["conv_algorithm"] = kernels::to_string(kernels::conv_algorithm());
    j["ablations"] = o.ablations;
    j["strategies"] = strategies;
    json stages = json::array();
    for (const auto& st : sum.stages) {
      json outs = json::array();
      for (const auto& x : st.outputs) outs.push_back(runner.rel(x));
      stages.push_back({{"name", st.name}, {"status", st.status}, {"reason", st.reason}, {"seconds", st.seconds},
                        {"outputs", outs}});
    }
    j["stages"] = stages;
    j["total_seconds"] = sum.seconds;
    j["report"] = runner.rel(report_dir / "report.md");
    write_text_atomic(dir / "run.json", j.dump(2) + "\n");
  }

  const PipelineOptions& o;
  const PipelinePreset& p;
  const int seeds;
  const int draws = o.detector_draws;
  const std::vector<std::string> strategies;
  const int threads;
  const fs::path dir;
  const fs::path demos = dir / "demos.h5", generic = dir / "ast_generic.safetensors", click = dir / "ast_click.safetensors",
                 report_dir = dir / "report", feats_generic = dir / "features_generic.h5",
                 feats_click = dir / "features_click.h5", click_weak = dir / "ast_click_weak.safetensors",
                 feats_click_weak = dir / "features_click_weak.h5";
  Runner runner;
  const json preset_json;
  std::vector<std::string> sweep_strategies;  // the sweep's strategies this run trains, in its order
  bool need_generic_feats = false, need_click_feats = false, finetune_writes_click_feats = false;
  bool weak_detector = false, weak_needs_feats = false;
  std::string weak_condition;
  std::vector<Policy> policies;
  std::vector<std::string> eval_files, eval_stages;
  std::set<std::string> report_rows;  // (name, condition) rows of the report
  std::string started;
};

}  // namespace

PipelineSummary run_pipeline(const PipelineOptions& o) {
  check_options(o);
  const fs::path dir(o.out);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) throw Error(o.out + ": cannot create the run directory");
  // One pipeline per run directory (its children lock their own outputs beneath it).
  const OutputLock lock((dir / ".pipeline").string(), "pipeline");
  Experiment experiment(o);
  experiment.print_header();
  experiment.add_stages();
  return experiment.run();
}

std::vector<PlannedStage> plan_pipeline(const PipelineOptions& o) {
  check_options(o);
  Experiment experiment(o);
  experiment.add_stages();
  return experiment.plan();
}

std::string format_plan(const std::vector<PlannedStage>& plan) {
  size_t w = 5;
  for (const auto& st : plan) w = std::max(w, st.name.size());
  std::string out;
  int runs = 0;
  for (const auto& st : plan) {
    runs += st.action != "skip";
    char buf[512];
    std::snprintf(buf, sizeof buf, "  %-6s  %-*s  %s\n", st.action.c_str(), static_cast<int>(w), st.name.c_str(),
                  st.reason.empty() ? "up to date" : st.reason.c_str());
    out += buf;
    if (!st.command.empty()) {
      std::string line = "         ";
      for (const auto& a : st.launcher)
        line += " " + (a.empty() || a.find_first_of(" \t'\"") != std::string::npos ? "'" + a + "'" : a);
      line += " ipress";
      for (const auto& a : st.process_options) line += " " + a;
      for (const auto& a : st.command)
        line += " " + (a.empty() || a.find_first_of(" \t'\"") != std::string::npos ? "'" + a + "'" : a);
      out += line + "\n";
    }
  }
  return out + "  (" + std::to_string(runs) + " of " + std::to_string(plan.size()) + " stages would run; nothing was run)\n";
}

PipelineOptions options_from_run_record(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(path + ": cannot open the run record");
  std::ostringstream text;
  text << f.rdbuf();
  const json j = json::parse(text.str(), nullptr, /*allow_exceptions=*/false);
  if (!j.is_object() || j.value("format", "") != "ipress.pipeline_run")
    throw Error(path + ": not a pipeline run record (run.json of `ipress pipeline`)");
  const json preset = j.value("preset", json::object());
  if (!preset.is_object() || !preset.contains("name") || !preset["name"].is_string())
    throw Error(path + ": the run record has no preset name");
  PipelineOptions o;
  o.preset = pipeline_preset(preset["name"].get<std::string>());
  o.preset.apply_json(preset, path);
  auto get = [&](const char* key, auto& into) {
    if (!j.contains(key)) return;
    try {
      into = j[key].get<std::decay_t<decltype(into)>>();
    } catch (const json::exception&) {
      throw Error(path + ": " + key + ": not a value of its kind (" + j[key].dump() + ")");
    }
  };
  get("seed", o.seed);
  get("seeds", o.seeds);
  get("detector_draws", o.detector_draws);
  get("sweep", o.sweep);
  get("ablations", o.ablations);
  get("strategies", o.strategies);
  get("import_hf", o.import_hf);
  get("policy_precision", o.policy_precision);
  return o;
}

std::string format_summary(const PipelineSummary& s) {
  std::ostringstream out;
  size_t w = 5;
  for (const auto& st : s.stages) w = std::max(w, st.name.size());
  char buf[512];
  std::snprintf(buf, sizeof buf, "\n%-*s  %-7s  %10s  %s\n", static_cast<int>(w), "stage", "status", "wall time", "output");
  out << buf;
  int ran = 0;
  for (const auto& st : s.stages) {
    ran += st.status == "ran" ? 1 : 0;
    std::snprintf(buf, sizeof buf, "%-*s  %-7s  %10s  %s\n", static_cast<int>(w), st.name.c_str(), st.status.c_str(),
                  st.status == "skipped" ? "-" : ProgressBar::format_duration(st.seconds).c_str(),
                  st.outputs.empty() ? "" : st.outputs.front().c_str());
    out << buf;
  }
  std::snprintf(buf, sizeof buf, "%-*s  %-7s  %10s\n", static_cast<int>(w), "total",
                (std::to_string(ran) + " ran").c_str(), ProgressBar::format_duration(s.seconds).c_str());
  out << buf;
  out << "\nreport: " << s.report_dir << "/report.md (figure: " << s.report_dir << "/forces.svg, run record: "
      << s.run_json << ")\n";
  return out.str();
}

}  // namespace ipress::pipeline
