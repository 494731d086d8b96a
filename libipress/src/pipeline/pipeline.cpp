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
  if (p.episodes < 2) throw Error("pipeline: --episodes must be >= 2 (train and valid split), got " + std::to_string(p.episodes));
  if (p.rollouts < 1) throw Error("pipeline: --rollouts must be >= 1, got " + std::to_string(p.rollouts));
  if (p.policy_steps < 1) throw Error("pipeline: --policy-steps must be >= 1, got " + std::to_string(p.policy_steps));
  if (p.policy_batch < 1) throw Error("pipeline: --policy-batch must be >= 1, got " + std::to_string(p.policy_batch));
  if (o.parallel_training < 0)
    throw Error("pipeline: --parallel-training must be >= 0 (0: one per thread), got " + std::to_string(o.parallel_training));
  if (o.seeds < 1) throw Error("pipeline: --seeds must be >= 1, got " + std::to_string(o.seeds));
  if (p.weak_finetune_epochs < 0)
    throw Error("pipeline: --weak-detector-epochs must be >= 0 (0: no weaker detector), got " +
                std::to_string(p.weak_finetune_epochs));
  pipeline_strategies(o);  // throws listing the names
  if (o.sweep)
    for (const auto& sname : p.sweep_strategies) diffusion::parse_strategy(sname);  // throws listing the names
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
        dir(o.out), runner(runner_options(o, threads)), preset_json(json::parse(p.to_json())) {
    if (o.sweep)
      for (const auto& n : strategies)
        if (std::count(p.sweep_strategies.begin(), p.sweep_strategies.end(), n)) sweep_strategies.push_back(n);
    need_generic_feats = needs(diffusion::Strategy::GenericEmbedding);
    need_click_feats = needs(diffusion::Strategy::DeepFusionEmbedding) || needs(diffusion::Strategy::DeepFusionLogits);
    // finetune-ast's final evaluation runs the detector over every window already (unless balanced
    // sampling evaluates a sample), so it writes the click feature cache too: no features stage.
    finetune_writes_click_feats = need_click_feats && p.negatives_per_positive == 0;
    weak_detector = !sweep_strategies.empty() && p.weak_finetune_epochs > 0;
    weak_needs_feats = false;
    if (weak_detector)
      for (const auto& n : sweep_strategies)
        weak_needs_feats = weak_needs_feats || diffusion::strategy_uses_features(diffusion::parse_strategy(n));
    weak_condition = "weaker click detector (" + std::to_string(p.weak_finetune_epochs) +
                     (p.weak_finetune_epochs == 1 ? " fine-tuning epoch)" : " fine-tuning epochs)");
  }

  void print_header() const {
    std::string list;
    for (const auto& x : strategies) list += (list.empty() ? "" : ", ") + x;
    std::printf("pipeline: preset %s -> %s (seed %llu, %d threads)\n%s  policies      %s\n", p.name.c_str(),
                o.out.c_str(), static_cast<unsigned long long>(o.seed), threads, p.describe().c_str(), list.c_str());
    if (!o.import_hf.empty()) std::printf("  (pretrain-ast imports %s instead of training)\n", o.import_hf.c_str());
    std::fflush(stdout);
  }

  /// Every stage, in the order they run.
  void add_stages() {
    add_collect();
    add_pretrain();
    // The click detector; with the sweep also a weaker one (fewer epochs, same seed and data), which
    // writes its own feature cache when deep fusion needs it.
    add_finetune("finetune-ast", click, feats_click, p.finetune_epochs, finetune_writes_click_feats);
    if (weak_detector)
      add_finetune("finetune-ast weak", click_weak, feats_click_weak, p.weak_finetune_epochs,
                   weak_needs_feats && p.negatives_per_positive == 0);
    if (need_generic_feats) add_features("generic", generic, feats_generic, "pretrain-ast");
    if (need_click_feats && !finetune_writes_click_feats) add_features("click", click, feats_click, "finetune-ast");
    if (weak_needs_feats && p.negatives_per_positive != 0)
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
    return ro;
  }
  uint64_t seed_of(int64_t stage) const { return runs::episode_seed(o.seed, stage); }
  bool needs(diffusion::Strategy want) const {
    for (const auto& s : strategies)
      if (diffusion::parse_strategy(s) == want) return true;
    return false;
  }
  // A feature cache is a stage's valid output when it was made from this AST over these demos.
  void validate_cache(const fs::path& cache, const fs::path& ast) const {
    const data::FeatureCache c(cache.string());
    require(c.matches(ast.string()), cache.string() + ": made from another AST than " + ast.string());
    require(c.episodes() == data::DatasetReader(demos.string()).episodes(),
            cache.string() + ": its episodes differ from " + demos.string() + "'s");
  }
  // What the report says made it.
  std::vector<std::pair<std::string, std::string>> provenance() const {
    return {{"ipress", version_string() + ", commit " + build_commit()},
            {"command", o.command_line.empty() ? std::string("(library call)") : o.command_line},
            {"matmul precision", kernels::to_string(kernels::matmul_precision())},
            {"preset", p.name + ", run seed " + std::to_string(o.seed) + ", " + std::to_string(seeds) + " training seed" +
                           (seeds == 1 ? "" : "s") + " per policy"},
            {"made", utc_now()}};
  }

  void add_collect() {
    Stage s;
    s.name = s.key = "collect";
    s.outputs = {demos};
    s.settings = {{"collect", preset_json["collect"]}, {"seed", seed_of(1)}};
    s.partial = {demos.string() + ".parts"};
    s.can_resume = [this] { return fs::exists(demos.string() + ".parts"); };
    s.run = [&](bool resume) {
      runs::CollectOptions c;
      c.episodes = p.episodes;
      c.out = demos.string();
      c.seed = seed_of(1);
      c.button_type = p.button_type;
      c.image_height = p.image_height;
      c.image_width = p.image_width;
      c.threads = threads;
      c.valid_fraction = p.valid_fraction;
      c.resume = resume;
      c.overwrite = !resume;
      c.progress = o.progress;
      const runs::CollectSummary r = runs::collect(c);
      std::printf("   %lld episodes (%lld resumed), %lld successful, %lld steps\n", static_cast<long long>(r.episodes),
                  static_cast<long long>(r.resumed), static_cast<long long>(r.successes), static_cast<long long>(r.steps));
    };
    s.validate = [this] { data::validate_dataset(demos.string()); };
    runner.add(std::move(s));
  }

  void add_pretrain() {
    Stage s;
    s.name = s.key = "pretrain-ast";
    s.outputs = {generic};
    s.settings = {{"pretrain_ast", preset_json["pretrain_ast"]}, {"seed", seed_of(2)}};
    if (!o.import_hf.empty()) {
      s.settings = {{"import_hf", fs::path(o.import_hf).filename().string()}, {"preset", p.ast_preset}};
      s.inputs = {fs::path(o.import_hf)};
    }
    s.run = [&](bool) {
      ast::PretrainOptions a;
      a.preset = p.ast_preset;
      a.tstride = p.ast_tstride;
      a.fstride = p.ast_fstride;
      a.out = generic.string();
      a.report = (dir / "ast_generic.json").string();
      a.steps = p.pretrain_steps;
      a.batch = p.pretrain_batch;
      a.valid_per_class = p.pretrain_valid_per_class;
      a.mix_probability = p.pretrain_mix;
      a.freq_mask = p.pretrain_freq_mask;
      a.time_mask = p.pretrain_time_mask;
      a.threads = threads;
      a.seed = seed_of(2);
      a.quiet = !o.progress;
      a.import_hf = o.import_hf;
      const ast::PretrainReport r = ast::pretrain_ast(a);
      std::printf("   held-out accuracy %.3f on %zu classes%s\n", r.accuracy, r.classes.size(),
                  r.mixture_clips > 0 ? (", mixture mAP " + std::to_string(r.mixture_map).substr(0, 5)).c_str() : "");
    };
    s.validate = [this] {
      const ast::AstCheckpoint c = ast::load_ast_checkpoint(generic.string());
      require(c.task == "generic", generic.string() + ": task '" + c.task + "', expected 'generic'");
    };
    runner.add(std::move(s));
  }

  void add_finetune(const std::string& name, const fs::path& out, const fs::path& feats, int epochs, bool write_feats) {
    Stage s;
    s.name = name;
    s.key = stage_key(name);
    s.outputs = {out};
    if (write_feats) s.outputs.push_back(feats);
    s.inputs = {demos, generic};
    s.after = {"collect", "pretrain-ast"};
    json settings = preset_json["finetune_ast"];
    settings["epochs"] = epochs;  // the preset's for the detector itself (the same record as before the sweep)
    s.settings = {{"finetune_ast", settings}, {"seed", seed_of(3)}};
    s.can_resume = [out] { return fs::exists(out); };
    const fs::path report = fs::path(out).replace_extension(".json");
    s.run = [&, out, feats, epochs, write_feats, report](bool resume) {
      ast::FinetuneOptions f;
      f.data = demos.string();
      f.init = generic.string();
      f.out = out.string();
      f.report = report.string();
      f.preset = p.finetune_preset;
      f.epochs = epochs;
      f.batch = p.finetune_batch;
      f.threads = threads;
      f.resume = resume;
      f.probe = p.finetune_probe;
      f.max_steps_per_epoch = p.finetune_max_steps_per_epoch;
      f.negatives_per_positive = p.negatives_per_positive;
      f.distractor_mix = p.finetune_distractor_mix;
      f.motor_mix = p.finetune_motor_mix;
      if (p.finetune_press_emphasis > 0) f.press_emphasis = p.finetune_press_emphasis;
      if (write_feats) f.features_out = feats.string();
      f.seed = seed_of(3);
      f.quiet = !o.progress;
      const ast::FinetuneReport r = ast::finetune_ast(f);
      std::printf("   click detector valid F1 %.3f, FN rate %.3f (%lld windows)\n", r.valid.f1, r.valid.fn_rate,
                  static_cast<long long>(r.valid.n));
    };
    s.validate = [&, out, feats, write_feats] {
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
    s.key = "features_" + which;
    s.outputs = {out};
    s.inputs = {demos, ast};
    s.after = {"collect", ast_stage};
    s.settings = json::object();
    s.run = [&, ast, out](bool) {
      ast::FeatureCacheOptions f;
      f.data = demos.string();
      f.ast = ast.string();
      f.out = out.string();
      f.threads = threads;
      f.force = true;
      f.quiet = !o.progress;
      ast::ensure_feature_cache(f);
    };
    // The same cache as `ipress features` (the two caches need each other's AST neither).
    s.group = "features";
    s.child_log = out.string() + ".stdout.log";
    s.partial.push_back(s.child_log);
    s.child_args = [&, ast, out](bool, int child_threads) {
      return std::vector<std::string>{"features", "--data", demos.string(), "--ast", ast.string(), "--out", out.string(),
                                      "--threads", std::to_string(child_threads), "--force"};
    };
    s.validate = [&, ast, out] { validate_cache(out, ast); };
    runner.add(std::move(s));
  }

  Hearing hearing(diffusion::Strategy strat, bool weak) const {
    Hearing h;
    if (strat == diffusion::Strategy::GenericEmbedding) {
      h = {generic, feats_generic, "pretrain-ast", "features generic"};
    } else if (weak && (strat == diffusion::Strategy::DeepFusionEmbedding || strat == diffusion::Strategy::DeepFusionLogits)) {
      h = {click_weak, feats_click_weak, "finetune-ast weak",
           p.negatives_per_positive == 0 ? "finetune-ast weak" : "features click-weak"};
    } else if (strat == diffusion::Strategy::DeepFusionEmbedding || strat == diffusion::Strategy::DeepFusionLogits) {
      h = {click, feats_click, "finetune-ast", finetune_writes_click_feats ? "finetune-ast" : "features click"};
    } else if (strat == diffusion::Strategy::SoftSensor) {
      h.ast = weak ? click_weak : click, h.ast_stage = weak ? "finetune-ast weak" : "finetune-ast";
    }
    return h;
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
    q.hear = hearing(q.strat, weak);
    policies.push_back(q);
  }

  void add_training(const Policy& q) {
    const diffusion::Strategy strat = q.strat;
    const fs::path policy = q.file;
    const fs::path ast = q.hear.ast, cache = q.hear.cache;
    const std::string ast_stage = q.hear.ast_stage, cache_stage = q.hear.cache_stage, name = q.strategy;
    const uint64_t seed = q.seed;
    Stage s;
    s.name = "train-policy " + q.label;
    s.key = stage_key(s.name);
    s.outputs = {policy};
    s.inputs = {demos};
    s.after = {"collect"};
    if (!ast.empty()) s.inputs.push_back(ast), s.after.push_back(ast_stage);
    if (!cache_stage.empty() && cache_stage != ast_stage) s.after.push_back(cache_stage);
    s.settings = {{"train_policy", preset_json["train_policy"]}, {"strategy", name}, {"seed", seed}};
    // The pooling is an input of the embedding strategies only: the others' records stay as they were.
    const nn::AstPooling pooling = diffusion::ast_feature_kind(strat) == diffusion::AstFeatureKind::Embedding
                                       ? p.policy_ast_pooling
                                       : nn::AstPooling::Cls;
    if (pooling == nn::AstPooling::Cls) s.settings["train_policy"].erase("ast_pooling");
    const std::string train_state = policy.string() + ".train.safetensors";
    s.partial = {train_state, policy.string() + ".ema-a.safetensors", policy.string() + ".ema-b.safetensors",
                 policy.string() + ".ema-partial.safetensors", policy.string() + ".log.jsonl",
                 policy.string() + ".loss.svg"};
    s.can_resume = [train_state] { return fs::exists(train_state); };
    const int64_t checkpoint_every = p.policy_steps >= 200 ? std::max<int64_t>(100, p.policy_steps / 10) : 0;
    s.run = [&, strat, policy, cache, seed, ast, checkpoint_every, pooling](bool resume) {
      // The AST checked for the strategy's task, its feature cache (made by the features stage,
      // reused here) and the source over it.
      const diffusion::AstBinding bind = diffusion::bind_ast(strat, ast.string(), demos.string(), policy.string(),
                                                             cache.string(), threads, !o.progress, pooling);
      diffusion::TrainOptions t;
      t.data_path = demos.string();
      t.out_path = policy.string();
      t.strategy = strat;
      t.preset = p.policy_preset;
      t.steps = p.policy_steps;
      t.batch_size = p.policy_batch;
      t.threads = threads;
      t.resume = resume;
      t.seed = seed;
      t.warmup_steps = p.policy_warmup_steps;
      t.checkpoint_every = checkpoint_every;
      t.features = bind.features.get();
      t.ast_path = bind.path;
      t.ast_hash = bind.hash;
      t.ast_task = bind.task;
      t.encoder = p.policy_encoder;
      t.down_dims = p.policy_down_dims;
      t.crop_fraction = p.policy_crop_fraction;
      t.keypoint_temperature = p.policy_keypoint_temperature;
      t.pad_after = p.policy_pad_after;
      t.low_dim_embed = p.policy_low_dim_embed;
      t.ast_pooling = pooling;
      if (p.policy_lr > 0) t.lr = p.policy_lr;
      t.progress = o.progress ? ProgressBar::Mode::Auto : ProgressBar::Mode::Quiet;
      const diffusion::TrainResult r = diffusion::train_policy(t);
      std::printf("   %lld steps, loss %.4g -> %.4g%s\n", static_cast<long long>(r.steps_done), r.first_loss,
                  r.last_loss, r.val_loss >= 0 ? (", valid " + std::to_string(r.val_loss)).c_str() : "");
    };
    // The same training as `ipress train-policy` (child process when trainings run at once).
    s.child_log = policy.string() + ".stdout.log";
    s.partial.push_back(s.child_log);
    s.group = "train-policy";
    s.child_args = [&, name, policy, cache, seed, ast, checkpoint_every, pooling](bool resume, int child_threads) {
      std::vector<std::string> a = {"train-policy", "--data", demos.string(), "--strategy", name,
                                    "--out", policy.string(), "--preset", p.policy_preset,
                                    "--steps", std::to_string(p.policy_steps), "--batch", std::to_string(p.policy_batch),
                                    "--threads", std::to_string(child_threads), "--seed", std::to_string(seed),
                                    "--warmup-steps", std::to_string(p.policy_warmup_steps), "--checkpoint-every",
                                    std::to_string(checkpoint_every)};
      if (!ast.empty()) a.insert(a.end(), {"--ast", ast.string()});
      if (!cache.empty()) a.insert(a.end(), {"--features", cache.string()});
      if (!p.policy_encoder.empty()) a.insert(a.end(), {"--encoder", p.policy_encoder});
      if (!p.policy_down_dims.empty()) {
        std::string d;
        for (int64_t x : p.policy_down_dims) d += (d.empty() ? "" : ",") + std::to_string(x);
        a.insert(a.end(), {"--down-dims", d});
      }
      if (p.policy_crop_fraction != 0) a.insert(a.end(), {"--crop-fraction", arg_number(p.policy_crop_fraction)});
      if (p.policy_keypoint_temperature != 0)
        a.insert(a.end(), {"--keypoint-temperature", arg_number(p.policy_keypoint_temperature)});
      if (p.policy_pad_after >= 0) a.insert(a.end(), {"--pad-after", std::to_string(p.policy_pad_after)});
      if (p.policy_low_dim_embed > 0) a.insert(a.end(), {"--low-dim-embed", std::to_string(p.policy_low_dim_embed)});
      if (pooling != nn::AstPooling::Cls) a.insert(a.end(), {"--ast-pooling", nn::ast_pooling_name(pooling)});
      if (p.policy_lr > 0) a.insert(a.end(), {"--lr", arg_number(p.policy_lr)});
      if (resume) a.push_back("--resume");
      return a;
    };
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
    const bool other_latency = latency_ms != p.audio_latency_ms;
    char lat[32];
    std::snprintf(lat, sizeof lat, "%g", latency_ms);
    if (other_latency) suffix += std::string("_lat") + lat;
    const fs::path eval_file = dir / ("eval_" + suffix + ".h5");
    const fs::path ast = q.hear.ast;
    const std::string ast_stage = q.hear.ast_stage;
    Stage s;
    s.name = "evaluate " + q.label + (other_latency ? std::string(" at ") + lat + " ms" : "");
    s.key = stage_key(s.name);
    s.outputs = {eval_file};
    s.inputs = {policy};
    s.after = {"train-policy " + q.label};
    if (!ast.empty()) s.inputs.push_back(ast), s.after.push_back(ast_stage);
    const uint64_t seed = seed_of(100);  // the same start poses for every policy
    json evaluate = preset_json["evaluate"];
    if (other_latency) evaluate["audio_latency_ms"] = latency_ms;
    s.settings = {{"evaluate", evaluate}, {"button_type", p.button_type}, {"seed", seed}};
    if (!condition.empty()) s.settings["condition"] = condition;
    // Finished rollouts of a killed attempt are kept (data/episode_store.h) and reused.
    s.partial = {data::EpisodeStore::parts_dir(eval_file.string())};
    s.can_resume = [eval_file] { return fs::exists(data::EpisodeStore::parts_dir(eval_file.string())); };
    s.run = [&, name, policy, eval_file, ast, seed, latency_ms, condition](bool resume) {
      eval::EvaluateOptions e;
      e.rollouts = p.rollouts;
      e.out = eval_file.string();
      e.seed = seed;
      e.threads = threads;
      e.video_first = p.video_first;
      e.overwrite = true;
      e.resume = resume;
      e.progress = o.progress;
      e.cell.button_type = p.button_type;
      if (p.rollout_time_limit_s > 0) e.expert.rollout.time_limit_s = p.rollout_time_limit_s;
      e.policy_name = name;
      e.condition = condition;
      e.audio_latency_s = latency_ms / 1000.0;
      const eval::EvaluationSummary r = eval::evaluate_checkpoint(e, policy.string(), ast.string());
      std::printf("   %s\n", eval::format_summary(name, r).c_str());
    };
    // The same evaluation as `ipress evaluate` (its results do not depend on the thread count).
    s.child_log = eval_file.string() + ".stdout.log";
    s.partial.push_back(s.child_log);
    s.group = "evaluate";
    s.child_args = [&, name, policy, eval_file, ast, seed, latency_ms, condition](bool resume, int child_threads) {
      std::vector<std::string> a = {"evaluate", "--policy", policy.string(), "--name", name,
                                    "--rollouts", std::to_string(p.rollouts), "--out", eval_file.string(),
                                    "--seed", std::to_string(seed), "--threads", std::to_string(child_threads),
                                    "--video-first", std::to_string(p.video_first), "--overwrite",
                                    "--button", p.button_type, "--audio-latency-ms", arg_number(latency_ms)};
      if (p.rollout_time_limit_s > 0) a.insert(a.end(), {"--time-limit", arg_number(p.rollout_time_limit_s)});
      if (!ast.empty()) a.insert(a.end(), {"--ast", ast.string()});
      if (!condition.empty()) a.insert(a.end(), {"--condition", condition});
      if (resume) a.push_back("--resume");
      return a;
    };
    const int64_t rollouts = p.rollouts;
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
      if (!q.weak) add_evaluation(q, p.audio_latency_ms, "");
    for (const std::string& name : strategies) report_rows.insert(name);
    if (!o.sweep) return;
    for (double lat : p.sweep_latencies_ms) {
      if (lat == p.audio_latency_ms) continue;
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
        add_evaluation(q, p.audio_latency_ms, weak_condition);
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
    j["version"] = 1;
    j["ipress_version"] = version_string();
    j["started_utc"] = started;
    j["updated_utc"] = utc_now();
    j["preset"] = preset_json;
    j["seed"] = o.seed;
    j["seeds"] = seeds;
    j["sweep"] = o.sweep;
    j["commit"] = build_commit();
    j["command"] = o.command_line;
    j["threads"] = threads;
    j["matmul_precision"] = kernels::to_string(kernels::matmul_precision());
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
