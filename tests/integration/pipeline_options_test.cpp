// One source per option (issue #19): every stage a pipeline runs receives the same options in its
// own process and as an `ipress` child process. For every preset, with every strategy, the sweep
// and two training seeds, each planned stage's command is run with --print-options and what the
// subcommand parsed must equal the options the in-process call gets (pipeline/pipeline.h
// plan_pipeline; both come from the stage's one make-options function, the command through its
// OptionTable's to_argv and the subcommand's table-made flags). A field the argv dropped or a flag
// that parses to something else fails here by its name.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "ipress/base/error.h"
#include "ipress/pipeline/pipeline.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

namespace {

using ipress::pipeline::PipelineOptions;
using ipress::pipeline::PlannedStage;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;
using json = nlohmann::json;

std::string quoted(const std::string& a) {
  std::string q = "'";
  for (char c : a) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// The differences between two option objects, key by key.
std::string differences(const json& in_process, const json& child) {
  std::string out;
  for (const auto& [k, v] : in_process.items())
    if (!child.contains(k)) out += "\n  " + k + ": " + v.dump() + " in process, missing in the child";
    else if (child[k] != v) out += "\n  " + k + ": " + v.dump() + " in process, " + child[k].dump() + " in the child";
  for (const auto& [k, v] : child.items())
    if (!in_process.contains(k)) out += "\n  " + k + ": only in the child (" + v.dump() + ")";
  return out;
}

// (Each child start loads the whole binary, ~0.2 s: the larger presets run one seed.)
void expect_children_receive_the_in_process_options(PipelineOptions o, const std::string& what, int seeds,
                                                     int detector_draws = 1) {
  ipress::testing::TempDir tmp;
  o.out = tmp.file("run");
  o.threads = 2;
  o.parallel_training = 2;
  o.executable = ipress_binary();
  o.ablations = true;
  o.sweep = true;
  o.seeds = seeds;
  o.detector_draws = detector_draws;
  const std::vector<PlannedStage> plan = ipress::pipeline::plan_pipeline(o);
  std::set<std::string> commands;
  int checked = 0;
  for (const PlannedStage& st : plan) {
    if (st.command.empty()) continue;
    std::string cmd = ipress_binary();
    for (const auto& a : st.process_options) cmd += " " + quoted(a);
    for (const auto& a : st.command) cmd += " " + quoted(a);
    const auto r = run_command(cmd + " --print-options");
    ASSERT_EQ(r.exit_code, 0) << what << ": " << st.name << ": " << cmd << "\n" << r.output;
    const json child = json::parse(r.output, nullptr, false);
    ASSERT_TRUE(child.is_object()) << what << ": " << st.name << ": not JSON:\n" << r.output;
    const json in_process = json::parse(st.options);
    EXPECT_EQ(in_process, child) << what << ": " << st.name << differences(in_process, child);
    commands.insert(st.command.front());
    ++checked;
  }
  // Every kind of stage that has a command was among them (the report has none).
  for (const char* c : {"collect", "pretrain-ast", "finetune-ast", "train-policy", "evaluate"})
    EXPECT_TRUE(commands.count(c)) << what << ": no " << c << " stage checked";
  EXPECT_GE(checked, 20) << what;
}

TEST(PipelineOptions, EveryPresetsChildStagesReceiveTheInProcessOptions) {
  for (const char* preset : {"micro", "quick", "paper"}) {
    PipelineOptions o;
    o.preset = ipress::pipeline::pipeline_preset(preset);
    const int seeds = std::string(preset) == "micro" ? 2 : 1;
    expect_children_receive_the_in_process_options(o, preset, seeds, seeds);
  }
  // Balanced sampling moves the click features into their own stages (features click,
  // features click-weak), and a few settings away from their defaults reach the children too.
  PipelineOptions o;
  o.preset = ipress::pipeline::pipeline_preset("micro");
  for (const char* s : {"finetune_ast.negatives_per_positive=2", "finetune_ast.lr=3e-4", "finetune_ast.probe=false",
                        "train_policy.pad_after=14", "train_policy.color_jitter=false", "train_policy.crop_fraction=0.8",
                        "evaluate.inference_steps=4", "pretrain_ast.lr=1e-3", "collect.valid_fraction=0.5"})
    o.preset.set(s);
  expect_children_receive_the_in_process_options(o, "micro with settings", 2, 2);  // + features click draw 2
}

// The options of the planned stage with this name (its `--print-options` JSON).
json planned(const std::vector<PlannedStage>& plan, const std::string& name) {
  for (const PlannedStage& st : plan)
    if (st.name == name) return json::parse(st.options);
  ADD_FAILURE() << "no planned stage '" << name << "'";
  return json::object();
}
bool has_stage(const std::vector<PlannedStage>& plan, const std::string& name) {
  for (const PlannedStage& st : plan)
    if (st.name == name) return true;
  return false;
}

// --detector-draws: each draw is finetune-ast with its own seed and files on the same inputs;
// training seed k of the strategies that hear the detector trains and is evaluated on draw
// (k mod draws); generic-embedding's policies, and draw 1's, are those of the one-detector study.
TEST(PipelineOptions, DetectorDrawsGiveEachSeedItsOwnDetector) {
  ipress::testing::TempDir tmp;
  PipelineOptions o;
  o.preset = ipress::pipeline::pipeline_preset("micro");
  o.out = tmp.file("run");
  o.seeds = 3;
  const std::vector<PlannedStage> one = ipress::pipeline::plan_pipeline(o);
  o.detector_draws = 3;
  const std::vector<PlannedStage> three = ipress::pipeline::plan_pipeline(o);
  EXPECT_FALSE(has_stage(one, "finetune-ast draw 2"));
  EXPECT_EQ(three.size(), one.size() + 2);
  const json d1 = planned(three, "finetune-ast"), d2 = planned(three, "finetune-ast draw 2"),
             d3 = planned(three, "finetune-ast draw 3");
  EXPECT_EQ(d1, planned(one, "finetune-ast"));
  EXPECT_NE(d2["seed"], d1["seed"]);
  EXPECT_NE(d3["seed"], d2["seed"]);
  EXPECT_NE(d3["seed"], d1["seed"]);
  EXPECT_EQ(d2["data"], d1["data"]);
  EXPECT_EQ(d2["init"], d1["init"]);
  EXPECT_NE(d2["out"], d1["out"]);
  json same = d2;
  for (const char* k : {"seed", "out", "report", "features"}) same[k] = d1[k];
  EXPECT_EQ(same, d1) << "a draw differs from the run's detector in more than its seed and files";
  for (const char* strategy : {"deep-fusion-embedding", "deep-fusion-logits", "soft-sensor"}) {
    const std::string s = strategy;
    EXPECT_EQ(planned(three, "train-policy " + s), planned(one, "train-policy " + s)) << s;
    for (int k = 2; k <= 3; ++k) {
      const std::string label = s + " seed " + std::to_string(k);
      const json t3 = planned(three, "train-policy " + label), t1 = planned(one, "train-policy " + label);
      const json d = k == 2 ? d2 : d3;
      EXPECT_EQ(t3["ast"], d["out"]) << label;
      EXPECT_EQ(t3["seed"], t1["seed"]) << label << ": the training seed is the study's";
      if (s != "soft-sensor") {
        EXPECT_EQ(t3["features"], d["features"]) << label;
      }
      EXPECT_EQ(planned(three, "evaluate " + label)["ast"], d["out"]) << label;
    }
  }
  for (const char* label : {"generic-embedding", "generic-embedding seed 2", "generic-embedding seed 3"})
    EXPECT_EQ(planned(three, std::string("train-policy ") + label), planned(one, std::string("train-policy ") + label))
        << label;

  // A run record replays its draws (`pipeline --config run.json`).
  const std::string record = tmp.file("run.json");
  std::ofstream(record, std::ios::binary)
      << "{\"format\": \"ipress.pipeline_run\", \"preset\": {\"name\": \"micro\"}, \"seeds\": 3, \"detector_draws\": 2}";
  const PipelineOptions replayed = ipress::pipeline::options_from_run_record(record);
  EXPECT_EQ(replayed.seeds, 3);
  EXPECT_EQ(replayed.detector_draws, 2);

  // More draws than seeds would leave a detector unused.
  o.detector_draws = 4;
  try {
    ipress::pipeline::plan_pipeline(o);
    ADD_FAILURE() << "4 draws for 3 seeds accepted";
  } catch (const ipress::Error& e) {
    EXPECT_NE(std::string(e.what()).find("--detector-draws must be from 1 to --seeds (3), got 4"), std::string::npos)
        << e.what();
  }
}

// The stage records' settings are what the child's options say of the Setting rows: a dry run of a
// finished micro run skips every stage (the records written by the run match the plan's), and a
// changed setting names itself.
TEST(PipelineOptions, DryRunSkipsAFinishedRunAndNamesAChangedSetting) {
  ipress::testing::TempDir tmp;
  const std::string base = ipress_binary() + " pipeline --preset micro --strategies oracle,soft-sensor --threads 2 --out " +
                           tmp.file("run");
  auto r = run_command(base);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_command(base + " --dry-run");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("(0 of 8 stages would run; nothing was run)"), std::string::npos) << r.output;
  r = run_command(base + " --dry-run --set train_policy.lr=3e-4");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("run     train-policy oracle"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("settings changed (train_policy.lr 0.0001 -> 0.0003)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("input stage 'train-policy oracle' re-ran"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("skip    finetune-ast"), std::string::npos) << r.output;
  // Nothing of the run was touched by the dry runs: it is still complete.
  r = run_command(base + " --dry-run");
  EXPECT_NE(r.output.find("(0 of 8 stages would run"), std::string::npos) << r.output;

  // --config replays the run: the same preset and strategies into another directory, and on the
  // same directory nothing to do.
  r = run_command(ipress_binary() + " pipeline --config " + tmp.file("run/run.json") + " --threads 2 --out " +
                  tmp.file("run") + " --dry-run");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("(0 of 8 stages would run"), std::string::npos) << r.output;
  r = run_command(ipress_binary() + " pipeline --config " + tmp.file("run/run.json") + " --preset micro --out " +
                  tmp.file("x") + " --dry-run");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("give one of --config and --preset"), std::string::npos) << r.output;
}

// --policy-precision: the policies' stages (train-policy, evaluate) get `--matmul-precision P`
// before their subcommand, which the subcommand accepts; the ASTs' stages get nothing and stay
// at the run's precision. --config replays it; a bad value is refused naming the option.
TEST(PipelineOptions, PolicyPrecisionReachesThePoliciesStagesAlone) {
  ipress::testing::TempDir tmp;
  PipelineOptions o;
  o.preset = ipress::pipeline::pipeline_preset("micro");
  o.out = tmp.file("run");
  o.threads = 2;
  o.executable = ipress_binary();
  o.policy_precision = "medium";
  int policy_stages = 0;
  for (const PlannedStage& st : ipress::pipeline::plan_pipeline(o)) {
    if (st.command.empty()) continue;
    const bool policy = st.command.front() == "train-policy" || st.command.front() == "evaluate";
    const std::vector<std::string> expected =
        policy ? std::vector<std::string>{"--matmul-precision", "medium"} : std::vector<std::string>{};
    EXPECT_EQ(st.process_options, expected) << st.name;
    policy_stages += policy;
  }
  EXPECT_EQ(policy_stages, 8);  // the four paper strategies, trained and evaluated

  const std::string base = ipress_binary() + " pipeline --preset micro --strategies oracle --threads 2";
  auto r = run_command(base + " --policy-precision medium --dry-run --out " + tmp.file("run"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("ipress --matmul-precision medium train-policy"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("ipress finetune-ast"), std::string::npos) << r.output;
  r = run_command(base + " --policy-precision low --dry-run --out " + tmp.file("run"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--policy-precision"), std::string::npos) << r.output;
  const std::string record = tmp.file("run.json");
  std::ofstream(record) << R"({"format": "ipress.pipeline_run", "preset": {"name": "micro"}, "strategies": ["oracle"],
                               "policy_precision": "medium"})";
  r = run_command(ipress_binary() + " pipeline --config " + record + " --threads 2 --dry-run --out " + tmp.file("r2"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("ipress --matmul-precision medium evaluate"), std::string::npos) << r.output;
  // The children, so started, parse the options the in-process stages get (last: the helper's
  // temporary directory is this test's).
  expect_children_receive_the_in_process_options(o, "micro, the policies at medium", 1);
}

TEST(PipelineOptions, BadSettingsAndRecordsNameTheProblem) {
  ipress::testing::TempDir tmp;
  const std::string base = ipress_binary() + " pipeline --preset micro --dry-run --out " + tmp.file("run");
  auto r = run_command(base + " --set train_policy.lr=fast");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("--set train_policy: lr: expected a finite number, got 'fast'"), std::string::npos) << r.output;
  r = run_command(base + " --set train_policy.learning_rate=1");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("learning_rate: not a train-policy setting (known: preset, steps"), std::string::npos) << r.output;
  r = run_command(base + " --set train_policy.seed=3");  // a Run row: the pipeline derives it
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("seed: not a train-policy setting"), std::string::npos) << r.output;
  r = run_command(base + " --set policy.lr=1");
  EXPECT_NE(r.output.find("unknown stage 'policy'"), std::string::npos) << r.output;
  r = run_command(base + " --set lr");
  EXPECT_NE(r.output.find("expected STAGE.KEY=VALUE"), std::string::npos) << r.output;

  const std::string record = tmp.file("run.json");
  auto write = [&](const std::string& text) { std::ofstream(record, std::ios::binary) << text; };
  write("{\"format\": \"ipress.pipeline_run\", \"preset\": {\"name\": \"micro\", \"train_policy\": {\"steps\": \"many\"}}}");
  r = run_command(ipress_binary() + " pipeline --dry-run --out " + tmp.file("r2") + " --config " + record);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find(record + ": preset: train_policy: steps: expected an integer, got \"many\""), std::string::npos)
      << r.output;
  write("{\"format\": \"ipress.pipeline_run\", \"preset\": {\"name\": \"micro\", \"render\": {}}}");
  r = run_command(ipress_binary() + " pipeline --dry-run --out " + tmp.file("r2") + " --config " + record);
  EXPECT_NE(r.output.find("render: not a stage"), std::string::npos) << r.output;
  write("[1, 2]");
  r = run_command(ipress_binary() + " pipeline --dry-run --out " + tmp.file("r2") + " --config " + record);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find(record + ": not a pipeline run record"), std::string::npos) << r.output;

  // A malformed stage flag is a command-line error (exit 2) naming the flag.
  r = run_command(ipress_binary() + " train-policy --data d.h5 --strategy oracle --out p.safetensors --steps 1e3");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--steps: expected an integer, got '1e3'"), std::string::npos) << r.output;
  r = run_command(ipress_binary() + " collect --episodes 2 --out d.h5 --image-size 72by96");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--image-size: must look like 240x320"), std::string::npos) << r.output;
}

}  // namespace
