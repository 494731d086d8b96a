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
    std::string preset = "quick", out, strategies;
    int64_t episodes = 0, rollouts = 0, policy_steps = 0, policy_batch = 0;
    int weak_epochs = 0;
    pipeline::PipelineOptions options;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "pipeline", "the whole experiment, resumable: collect -> pretrain-ast -> finetune-ast -> train-policy -> "
                  "evaluate -> wasserstein-report");
  sub->add_option("--preset", a->preset, "micro (test size) | quick (~30 min on 2 cores) | paper")->capture_default_str();
  sub->add_option("--out", a->options.out, "run directory (runs/NAME); re-running resumes it")->required();
  sub->add_flag("--ablations", a->options.ablations, "also the vision-only and oracle policies");
  sub->add_option("--strategies", a->strategies, "comma-separated strategies instead of the paper's four (+ ablations)");
  sub->add_option("--threads", a->options.threads, "threads (0: all cores)")->capture_default_str();
  sub->add_option("--seed", a->options.seed, "run seed (each stage derives its own)")->capture_default_str();
  sub->add_option("--seeds", a->options.seeds,
                  "training seeds per policy (the multi-seed study): every strategy trained and evaluated at N seeds on "
                  "the same demonstrations, detector and start poses; seed 1 is the single-seed run's, so adding seeds "
                  "to a run reuses it")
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
  sub->add_option("--import-hf", a->options.import_hf,
                  "start from a Hugging Face AST safetensors file (converted by pretrain-ast) instead of pretraining");
  sub->callback([a, sub]() {
    pipeline::PipelineOptions o = a->options;
    o.executable = self_executable();
    o.command_line = command_line();
    o.preset = pipeline::pipeline_preset(a->preset);
    // Given overrides replace the preset's values (run_pipeline rejects unusable ones).
    auto given = [sub](const char* name) { return sub->get_option(name)->count() > 0; };
    if (given("--episodes")) o.preset.episodes = a->episodes;
    if (given("--rollouts")) o.preset.rollouts = a->rollouts;
    if (given("--policy-steps")) o.preset.policy_steps = a->policy_steps;
    if (given("--policy-batch")) o.preset.policy_batch = a->policy_batch;
    if (given("--weak-detector-epochs")) o.preset.weak_finetune_epochs = a->weak_epochs;
    std::stringstream ss(a->strategies);
    for (std::string s; std::getline(ss, s, ',');)
      if (!s.empty()) o.strategies.push_back(s);
    const pipeline::PipelineSummary summary = pipeline::run_pipeline(o);
    std::printf("%s", pipeline::format_summary(summary).c_str());
  });
}

}  // namespace ipress::apps
