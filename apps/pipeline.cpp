// ipress pipeline: the whole experiment in one resumable run (pipeline/pipeline.h).
#include <cstdio>
#include <memory>
#include <sstream>
#include <string>

#include "commands.h"
#include "runtime_env.h"
#include "ipress/pipeline/pipeline.h"

namespace ipress::apps {

void add_pipeline_command(CLI::App& app) {
  struct Args {
    std::string preset = "quick", out, strategies, config;
    std::vector<std::string> sets;
    bool dry_run = false;
    int64_t episodes = 0, rollouts = 0, policy_steps = 0, policy_batch = 0;
    int weak_epochs = 0;
    pipeline::PipelineOptions options;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "pipeline", "the whole experiment, resumable: collect -> pretrain-ast -> finetune-ast -> train-policy -> "
                  "evaluate -> wasserstein-report");
  sub->add_option("--preset", a->preset, "micro (test size) | quick (~30 min on 2 cores) | paper")->capture_default_str();
  sub->add_option("--config", a->config,
                  "replay a recorded run: its run.json's preset (every stage's settings), seeds, strategies, sweep "
                  "(instead of --preset; the other options still apply on top)");
  sub->add_option("--out", a->options.out, "run directory (runs/NAME); re-running resumes it")->required();
  sub->add_option("--set", a->sets,
                  "override any stage setting, STAGE.KEY=VALUE (stages: collect, pretrain_ast, finetune_ast, "
                  "train_policy, evaluate, sweep; keys as in run.json's preset), e.g. --set train_policy.lr=3e-4; "
                  "repeatable");
  sub->add_flag("--dry-run", a->dry_run,
                "print what would run and why, each stage with its ipress command, and exit (nothing is run, "
                "written or removed)");
  sub->add_flag("--ablations", a->options.ablations, "also the vision-only and oracle policies");
  sub->add_option("--strategies", a->strategies, "comma-separated strategies instead of the paper's four (+ ablations)");
  sub->add_option("--threads", a->options.threads, "threads (0: all cores)")->capture_default_str();
  sub->add_option("--seed", a->options.seed, "run seed (each stage derives its own)")->capture_default_str();
  sub->add_option("--seeds", a->options.seeds,
                  "training seeds per policy (the multi-seed study): every strategy trained and evaluated at N seeds on "
                  "the same demonstrations and start poses (and detector, unless --detector-draws); seed 1 is the single-seed run's, so adding seeds "
                  "to a run reuses it")
      ->capture_default_str();
  sub->add_option("--detector-draws", a->options.detector_draws,
                  "click detectors fine-tuned, each with its own seed (1 to --seeds): training seed k of the "
                  "strategies that hear the detector uses detector ((k - 1) mod N) + 1, so --detector-draws equal to "
                  "--seeds reruns the detector with every seed; detector 1 is the single-seed run's")
      ->capture_default_str();
  sub->add_flag("--sweep", a->options.sweep,
                "also evaluate the sweep strategies (soft-sensor, deep-fusion-embedding) at other audio latencies "
                "(0, 150, 300 ms) and train and evaluate them with a weaker click detector (--weak-detector-epochs)");
  sub->add_option("--weak-detector-epochs", a->weak_epochs,
                  "the sweep's weaker click detector: fine-tuning epochs (the preset's: 8 of quick's 16; 0: no weaker "
                  "detector, the latency sweep only)");
  sub->add_option("--episodes", a->episodes, "override the preset's number of demonstrations");
  sub->add_option("--rollouts", a->rollouts, "override the preset's rollouts per policy");
  sub->add_option("--policy-steps", a->policy_steps, "override the preset's policy training steps");
  sub->add_option("--policy-batch", a->policy_batch, "override the preset's policy batch size");
  sub->add_option("--parallel-training", a->options.parallel_training,
                  "policies trained, then evaluated, at once as child processes, threads split between them "
                  "(0: one per thread; 1: one after another)")
      ->capture_default_str();
  sub->add_option("--launcher", a->options.launcher,
                  "run the stages that split over MPI ranks through this launcher, one at a time, e.g. "
                  "\"mpirun -np 4 --hostfile hosts\" (--threads is then each rank's)");
  sub->add_option("--policy-precision", a->options.policy_precision,
                  "matrix products of the policies' training and evaluation: highest (float32) or medium "
                  "(bfloat16 inputs, float32 sums); the ASTs stay at the run's --matmul-precision (default: the run's)")
      ->check(CLI::IsMember({"highest", "medium"}));
  sub->add_option("--import-hf", a->options.import_hf,
                  "start from a Hugging Face AST safetensors file (converted by pretrain-ast) instead of pretraining");
  sub->callback([a, sub]() {
    auto given = [sub](const char* name) { return sub->get_option(name)->count() > 0; };
    if (given("--config") && given("--preset")) throw CLI::ValidationError("--config", "give one of --config and --preset");
    pipeline::PipelineOptions o = a->options;
    if (given("--config")) {
      const pipeline::PipelineOptions recorded = pipeline::options_from_run_record(a->config);
      o.preset = recorded.preset;
      if (!given("--seed")) o.seed = recorded.seed;
      if (!given("--seeds")) o.seeds = recorded.seeds;
      if (!given("--detector-draws")) o.detector_draws = recorded.detector_draws;
      if (!given("--sweep")) o.sweep = recorded.sweep;
      if (!given("--ablations")) o.ablations = recorded.ablations;
      if (!given("--import-hf")) o.import_hf = recorded.import_hf;
      if (!given("--strategies")) o.strategies = recorded.strategies;
      if (!given("--policy-precision")) o.policy_precision = recorded.policy_precision;
    } else {
      o.preset = pipeline::pipeline_preset(a->preset);
    }
    o.executable = self_executable();
    o.command_line = command_line();
    // Given overrides replace the preset's values (run_pipeline rejects unusable ones).
    if (given("--episodes")) o.preset.collect.episodes = a->episodes;
    if (given("--rollouts")) o.preset.evaluate.rollouts = a->rollouts;
    if (given("--policy-steps")) o.preset.train.steps = a->policy_steps;
    if (given("--policy-batch")) o.preset.train.batch_size = a->policy_batch;
    if (given("--weak-detector-epochs")) o.preset.sweep.weak_finetune_epochs = a->weak_epochs;
    for (const std::string& assignment : a->sets) o.preset.set(assignment);
    std::stringstream ss(a->strategies);
    for (std::string s; std::getline(ss, s, ',');)
      if (!s.empty()) o.strategies.push_back(s);
    if (a->dry_run) {
      std::printf("pipeline: dry run, preset %s -> %s\n%s", o.preset.name.c_str(), o.out.c_str(),
                  pipeline::format_plan(pipeline::plan_pipeline(o)).c_str());
      return;
    }
    const pipeline::PipelineSummary summary = pipeline::run_pipeline(o);
    std::printf("%s", pipeline::format_summary(summary).c_str());
  });
}

}  // namespace ipress::apps
