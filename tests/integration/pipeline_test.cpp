// ipress pipeline --preset micro end to end: every artefact opens and is consistent (datasets valid,
// checkpoints load with the right task/strategy, feature caches match their AST, eval files carry
// their summary, report.json agrees with the eval files' attributes), a second run skips every
// stage, deleting one policy re-runs only that policy, its evaluation and the report, and a changed
// eval file makes only the report stale while an invalid one is rebuilt. Bad options fail clearly.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "ipress/ast/click_detector.h"
#include "ipress/data/dataset.h"
#include "ipress/data/feature_cache.h"
#include "ipress/diffusion/policy.h"
#include "ipress/io/checkpoint.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

namespace fs = std::filesystem;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;
using json = nlohmann::json;

namespace {

// All six strategies: the paper's four and the two ablations.
const std::vector<std::string> kStrategies = {"generic-embedding", "deep-fusion-embedding", "deep-fusion-logits",
                                              "soft-sensor",       "vision-only",           "oracle"};

json read_json(const fs::path& p) {
  std::ifstream f(p);
  if (!f) throw std::runtime_error("cannot open " + p.string());
  return json::parse(f);
}

/// stage name -> status in run.json
std::map<std::string, std::string> statuses(const fs::path& run_dir) {
  std::map<std::string, std::string> m;
  const json run = read_json(run_dir / "run.json");
  for (const auto& s : run["stages"]) m[s["name"]] = s["status"];
  return m;
}

void check_artefacts(const fs::path& dir) {
  SCOPED_TRACE("artefacts of " + dir.string());
  ipress::data::validate_dataset((dir / "demos.h5").string());
  const ipress::data::DatasetReader demos((dir / "demos.h5").string());
  ASSERT_EQ(demos.episodes().size(), 4u);

  const auto generic = ipress::ast::load_ast_checkpoint((dir / "ast_generic.safetensors").string());
  EXPECT_EQ(generic.task, "generic");
  const auto click = ipress::ast::load_ast_checkpoint((dir / "ast_click.safetensors").string());
  EXPECT_EQ(click.task, "click");
  EXPECT_EQ(click.model->config().num_classes, 1);
  for (const char* which : {"generic", "click"}) {
    const ipress::data::FeatureCache fc((dir / ("features_" + std::string(which) + ".h5")).string());
    EXPECT_TRUE(fc.matches((dir / ("ast_" + std::string(which) + ".safetensors")).string())) << which;
    EXPECT_EQ(fc.episodes(), demos.episodes());
  }

  // Eval files: summary attributes, one entry per rollout.
  std::map<std::string, json> eval_attrs;  // policy name -> attrs
  for (const std::string& s : kStrategies) {
    const auto policy = ipress::diffusion::load_policy((dir / ("policy_" + s + ".safetensors")).string());
    EXPECT_EQ(ipress::diffusion::strategy_name(policy->config().strategy), s);
    const ipress::data::DatasetReader ev((dir / ("eval_" + s + ".h5")).string());
    EXPECT_EQ(ev.info().kind, ipress::data::EpisodeKind::Rollouts) << s;
    EXPECT_EQ(ev.episodes().size(), 2u) << s;
    const auto d = ev.file().open_group("data");
    json a;
    a["policy"] = d.attr_string("policy");
    a["strategy"] = d.attr_string("strategy");
    a["successes"] = d.attr_int("successes");
    a["rollouts"] = d.attr_int("rollouts");
    a["success_rate"] = d.attr_double("success_rate");
    a["lo"] = d.attr_double("success_ci95_lower");
    a["hi"] = d.attr_double("success_ci95_upper");
    if (d.has_attr("peak_fz_n_median")) a["median"] = d.attr_double("peak_fz_n_median");
    EXPECT_EQ(a["strategy"], s);
    EXPECT_EQ(a["rollouts"], 2);
    eval_attrs[a["policy"]] = a;
  }

  // The report agrees with the eval files; every number is finite.
  const fs::path rd = dir / "report";
  for (const char* f : {"report.md", "forces.svg", "forces.csv"}) {
    EXPECT_TRUE(fs::is_regular_file(rd / f)) << f;
    EXPECT_GT(fs::file_size(rd / f), 0u) << f;
  }
  const json r = read_json(rd / "report.json");
  EXPECT_EQ(r["format"], "ipress.wasserstein_report");
  EXPECT_EQ(r["expert"]["episodes"], 4);
  // The expert's row from the demonstrations' own attributes (median of the successful peak forces).
  std::vector<double> expert_peaks;
  for (const auto& ep : demos.episodes()) {
    const auto m = demos.meta(ep);
    if (m.success) expert_peaks.push_back(m.peak_fz_n);
  }
  ASSERT_FALSE(expert_peaks.empty());
  std::sort(expert_peaks.begin(), expert_peaks.end());
  const size_t ne = expert_peaks.size();
  const double expert_median = ne % 2 ? expert_peaks[ne / 2] : 0.5 * (expert_peaks[ne / 2 - 1] + expert_peaks[ne / 2]);
  EXPECT_EQ(r["expert"]["successes"], static_cast<int64_t>(ne));
  EXPECT_NEAR(r["expert"]["peak_fz_n"]["median"].get<double>(), expert_median, 1e-9);
  int64_t successes_total = static_cast<int64_t>(ne);
  ASSERT_EQ(r["policies"].size(), kStrategies.size());
  std::set<std::string> seen;
  for (const json& p : r["policies"]) {
    const std::string name = p["name"];
    SCOPED_TRACE("report row " + name);
    ASSERT_TRUE(eval_attrs.count(name));
    seen.insert(name);
    const json& a = eval_attrs[name];
    EXPECT_EQ(p["successes"], a["successes"]);
    EXPECT_EQ(p["episodes"], a["rollouts"]);
    EXPECT_NEAR(p["success_rate"].get<double>(), a["success_rate"].get<double>(), 1e-12);
    EXPECT_NEAR(p["success_ci95"][0].get<double>(), a["lo"].get<double>(), 1e-12);
    EXPECT_NEAR(p["success_ci95"][1].get<double>(), a["hi"].get<double>(), 1e-12);
    EXPECT_TRUE(std::isfinite(p["success_posterior_mean"].get<double>()));
    successes_total += a["successes"].get<int64_t>();
    if (a["successes"].get<int64_t>() == 0) {
      EXPECT_TRUE(p["w1_n"].is_null());
      EXPECT_TRUE(p["peak_fz_n"].is_null());
    } else {
      ASSERT_TRUE(p["w1_n"].is_number());
      EXPECT_TRUE(std::isfinite(p["w1_n"].get<double>()));
      EXPECT_GE(p["w1_n"].get<double>(), 0.0);
      EXPECT_NEAR(p["peak_fz_n"]["median"].get<double>(), a["median"].get<double>(), 1e-9);
    }
  }
  EXPECT_EQ(seen.size(), kStrategies.size());
  {  // forces.csv: a header and one line per successful episode (expert and policies)
    std::ifstream csv(rd / "forces.csv");
    int64_t lines = 0;
    for (std::string line; std::getline(csv, line);) lines += line.empty() ? 0 : 1;
    EXPECT_EQ(lines, 1 + successes_total);
  }

  const json run = read_json(dir / "run.json");
  EXPECT_EQ(run["format"], "ipress.pipeline_run");
  EXPECT_EQ(run["preset"]["name"], "micro");
  EXPECT_EQ(run["report"], "report/report.md");
  for (const json& s : run["stages"]) EXPECT_TRUE(std::isfinite(s["seconds"].get<double>())) << s["name"];
}

}  // namespace

TEST(Pipeline, MicroRunResumesAndRebuildsWhatIsStale) {
  ipress::testing::TempDir tmp;
  const fs::path dir = tmp.path / "run";
  const std::string cmd = ipress_binary() + " pipeline --preset micro --ablations --threads 2 --seed 3 --out " + dir.string();

  auto r = run_command(cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("report: "), std::string::npos) << r.output;
  const auto first = statuses(dir);
  // collect, pretrain, finetune (which writes the click feature cache), the generic feature cache,
  // 6 x (train + evaluate), report
  EXPECT_EQ(first.size(), 1u + 1 + 1 + 1 + 12 + 1);
  for (const auto& [name, status] : first) EXPECT_EQ(status, "ran") << name;
  check_artefacts(dir);
  // With 2 threads the six trainings ran two at a time, as `ipress train-policy` children of 1
  // thread each, with their output in a log beside each policy.
  EXPECT_NE(r.output.find("running 6 stages, 2 at a time, 1 thread each"), std::string::npos) << r.output;
  // pretrain-ast (no demonstrations read) ran beside collect as a child with both threads
  EXPECT_NE(r.output.find("running pretrain-ast beside collect, with 2 threads"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::file_size(dir / "ast_generic.safetensors.stdout.log") > 0);
  for (const char* s : {"generic-embedding", "oracle"}) {
    EXPECT_TRUE(fs::file_size(dir / ("policy_" + std::string(s) + ".safetensors.stdout.log")) > 0) << s;
    EXPECT_TRUE(fs::file_size(dir / ("eval_" + std::string(s) + ".h5.stdout.log")) > 0) << s;
  }

  // Again: everything is up to date.
  r = run_command(cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const auto& [name, status] : statuses(dir)) EXPECT_EQ(status, "skipped") << name;

  // One policy gone: only it, its evaluation and the report re-run.
  fs::remove(dir / "policy_oracle.safetensors");
  r = run_command(cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::set<std::string> rerun = {"train-policy oracle", "evaluate oracle", "wasserstein-report"};
  for (const auto& [name, status] : statuses(dir)) EXPECT_EQ(status, rerun.count(name) ? "ran" : "skipped") << name;
  check_artefacts(dir);

  // An input of the report changed behind the pipeline's back (still a valid eval file of the
  // oracle): only the report is stale.
  {
    auto f = ipress::data::h5::File::open((dir / "eval_oracle.h5").string(), ipress::data::h5::File::Mode::ReadWrite);
    f.set_attr("edited_by_hand", int64_t{1});
    f.close();
  }
  r = run_command(cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const auto& [name, status] : statuses(dir))
    EXPECT_EQ(status, name == "wasserstein-report" ? "ran" : "skipped") << name;
  EXPECT_NE(r.output.find("inputs changed"), std::string::npos) << r.output;

  // An output that no longer validates (another policy's evaluation in its place) is rebuilt.
  fs::copy_file(dir / "eval_vision-only.h5", dir / "eval_oracle.h5", fs::copy_options::overwrite_existing);
  r = run_command(cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::set<std::string> rebuilt = {"evaluate oracle", "wasserstein-report"};
  for (const auto& [name, status] : statuses(dir)) EXPECT_EQ(status, rebuilt.count(name) ? "ran" : "skipped") << name;
  EXPECT_NE(r.output.find("does not validate"), std::string::npos) << r.output;

  // A child-process training is the in-process one: two policies of the first (parallel, 1
  // thread each) run, retrained one after another in the pipeline's own process with 1 thread,
  // are the same bytes.
  auto bytes = [](const fs::path& p) {
    std::ifstream f(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
  };
  // Their evaluations, also child processes in the first run, come out the same in-process.
  auto peaks = [](const fs::path& p) {
    auto f = ipress::data::h5::File::open(p.string(), ipress::data::h5::File::Mode::ReadOnly);
    const auto d = f.open_group("data");
    std::vector<double> v = {d.attr_double("success_rate")};
    for (int64_t i = 0; i < d.attr_int("rollouts"); ++i) v.push_back(d.open_group("rollout_" + std::to_string(i)).attr_double("peak_fz"));
    return v;
  };
  const fs::path a = dir / "policy_generic-embedding.safetensors", b = dir / "policy_deep-fusion-embedding.safetensors";
  const std::string a0 = bytes(a), b0 = bytes(b);
  const std::vector<double> ea = peaks(dir / "eval_generic-embedding.h5");
  fs::remove(a);
  fs::remove(b);
  r = run_command(ipress_binary() + " pipeline --preset micro --ablations --threads 1 --parallel-training 1 --seed 3 --out " +
                  dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output.find(" at a time, "), std::string::npos) << r.output;
  EXPECT_TRUE(bytes(a) == a0);
  EXPECT_TRUE(bytes(b) == b0);
  EXPECT_EQ(peaks(dir / "eval_generic-embedding.h5"), ea);

  // The policies alone at medium (--policy-precision): their trainings and evaluations re-run, as
  // children given --matmul-precision medium, and say why; the ASTs and their caches stay float32's.
  r = run_command(cmd + " --policy-precision medium");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const auto& [name, status] : statuses(dir)) {
    const bool policy_stage = name.rfind("train-policy ", 0) == 0 || name.rfind("evaluate ", 0) == 0;
    EXPECT_EQ(status, policy_stage || name == "wasserstein-report" ? "ran" : "skipped") << name;
  }
  EXPECT_NE(r.output.find("matmul precision highest -> medium"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("the policies' training and evaluation: medium"), std::string::npos) << r.output;
  EXPECT_EQ(read_json(dir / "run.json")["policy_precision"], "medium");
  EXPECT_EQ(read_json(dir / "run.json")["matmul_precision"], "highest");
  EXPECT_NE(bytes(a).find(R"("ipress.matmul_precision":"medium")"), std::string::npos);
  EXPECT_NE(bytes(dir / "ast_click.safetensors").find(R"("ipress.matmul_precision":"highest")"), std::string::npos);
  {
    auto f = ipress::data::h5::File::open((dir / "eval_oracle.h5").string(), ipress::data::h5::File::Mode::ReadOnly);
    EXPECT_EQ(f.open_group("data").attr_string("matmul_precision"), "medium");
  }
  const std::string report = bytes(dir / "report" / "report.md");
  EXPECT_NE(report.find("highest (the policies' training and evaluation: medium)"), std::string::npos) << report;
  // and again: up to date at that precision
  r = run_command(cmd + " --policy-precision medium");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const auto& [name, status] : statuses(dir)) EXPECT_EQ(status, "skipped") << name;

  // Continued at another matmul precision: its outputs would differ, so every stage is redone.
  r = run_command(ipress_binary() + " --matmul-precision medium" + cmd.substr(ipress_binary().size()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const auto& [name, status] : statuses(dir)) EXPECT_EQ(status, "ran") << name;
  EXPECT_EQ(read_json(dir / "run.json")["matmul_precision"], "medium");
}

TEST(Pipeline, BadOptionsFailClearly) {
  ipress::testing::TempDir tmp;
  auto r = run_command(ipress_binary() + " pipeline --preset huge --out " + tmp.file("x"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("unknown preset 'huge'"), std::string::npos) << r.output;
  r = run_command(ipress_binary() + " pipeline --preset micro --strategies oracle,telepathy --out " + tmp.file("y"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("telepathy"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(tmp.file("y") + "/demos.h5"));
  r = run_command(ipress_binary() + " pipeline --preset micro --rollouts 0 --out " + tmp.file("z"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--rollouts must be >= 1, got 0"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(tmp.file("z")));
  r = run_command(ipress_binary() + " pipeline --preset micro --parallel-training -1 --out " + tmp.file("p"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--parallel-training must be >= 0"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(tmp.file("p")));
  r = run_command(ipress_binary() + " pipeline --preset micro --sweep --weak-detector-epochs -2 --out " + tmp.file("w"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--weak-detector-epochs must be >= 0 (0: no weaker detector), got -2"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(tmp.file("w")));
}

TEST(Pipeline, ASecondRunOnTheSameDirectoryIsRefused) {
  ipress::testing::TempDir tmp;
  const std::string dir = tmp.file("run");
  // The first run in the background; its pid from the shell.
  auto r = run_command(ipress_binary() + " pipeline --preset micro --strategies oracle --threads 1 --out " + dir + " > " +
                       tmp.file("first.log") + " 2>&1 & echo $!");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string pid = r.output.substr(0, r.output.find_first_not_of("0123456789"));
  ASSERT_FALSE(pid.empty()) << r.output;
  for (int i = 0; i < 300 && !fs::exists(dir + "/.pipeline.lock"); ++i) ::usleep(100000);
  ASSERT_TRUE(fs::exists(dir + "/.pipeline.lock"));
  r = run_command(ipress_binary() + " pipeline --preset micro --strategies oracle --threads 1 --out " + dir);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find(dir + "/.pipeline: another process is writing this output (pid " + pid), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("pipeline refuses to run beside it"), std::string::npos) << r.output;
  run_command("kill -9 " + pid);
}

TEST(Pipeline, ImportsAHuggingFaceAstInsteadOfPretraining) {
  ipress::testing::TempDir tmp;
  const fs::path dir = tmp.path / "run";
  const std::string hf = std::string(IPRESS_FIXTURES_DIR) + "/hf_ast_small/model.safetensors";
  auto r = run_command(ipress_binary() + " pipeline --preset micro --strategies generic-embedding --threads 2 --import-hf " +
                       hf + " --out " + dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto generic = ipress::ast::load_ast_checkpoint((dir / "ast_generic.safetensors").string());
  EXPECT_EQ(generic.task, "generic");
  EXPECT_EQ(generic.model->config().hidden_size, 32);  // the fixture's config.json, not ast-tiny's 192
  EXPECT_EQ(generic.classes.size(), 7u);
  EXPECT_EQ(ipress::data::FeatureCache((dir / "features_generic.h5").string()).embedding_dim(), 32);
  EXPECT_EQ(read_json(dir / "ast_generic.json")["source"], hf);

  r = run_command(ipress_binary() + " pipeline --preset micro --import-hf " + tmp.file("none.safetensors") +
                  " --out " + tmp.file("run2"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("none.safetensors: Hugging Face AST file not found"), std::string::npos) << r.output;
}

// The multi-seed study and the sweep on the micro preset: adding a seed to a finished run reuses
// its stages, the report groups the seeds of each policy, the sweep adds its conditions, and a
// second run of the same command skips everything.
TEST(Pipeline, StudyAddsSeedsAndTheSweepToAFinishedRun) {
  ipress::testing::TempDir tmp;
  const fs::path dir = tmp.path / "study";
  const std::string base = ipress_binary() + " pipeline --preset micro --strategies oracle,soft-sensor,deep-fusion-embedding "
                                             "--threads 2 --seed 5 --out " + dir.string();
  auto r = run_command(base);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto one = statuses(dir);

  r = run_command(base + " --seeds 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto two = statuses(dir);
  for (const auto& [name, status] : two) {
    const bool second_seed = name.find(" seed 2") != std::string::npos;
    const bool expected_run = second_seed || name == "wasserstein-report";
    EXPECT_EQ(status, expected_run ? "ran" : "skipped") << name;
    if (!second_seed) {
      EXPECT_TRUE(one.count(name)) << name;
    }
  }
  EXPECT_EQ(two.size(), one.size() + 6);  // 3 trainings and 3 evaluations more
  for (const char* s : {"oracle", "soft-sensor", "deep-fusion-embedding"}) {
    EXPECT_TRUE(fs::exists(dir / ("policy_" + std::string(s) + "_s2.safetensors"))) << s;
    EXPECT_TRUE(fs::exists(dir / ("eval_" + std::string(s) + "_s2.h5"))) << s;
  }
  json rep = read_json(dir / "report" / "report.json");
  EXPECT_EQ(rep["version"], 2);
  ASSERT_EQ(rep["policies"].size(), 3u);
  EXPECT_TRUE(rep["bootstrap"]["paired"].get<bool>());
  EXPECT_EQ(rep["pairwise"].size(), 6u);
  EXPECT_NE(rep["provenance"]["command"].get<std::string>().find("--seeds 2"), std::string::npos);
  EXPECT_NE(rep["provenance"]["ipress"].get<std::string>().find("commit"), std::string::npos);
  EXPECT_EQ(rep["provenance"]["matmul precision"], "highest");
  for (const json& p : rep["policies"]) {
    SCOPED_TRACE(p["name"].get<std::string>());
    ASSERT_EQ(p["seeds"].size(), 2u);
    EXPECT_NE(p["seeds"][0]["training_seed"], p["seeds"][1]["training_seed"]);
    EXPECT_EQ(p["seeds"][0]["eval_seed"], p["seeds"][1]["eval_seed"]);
    EXPECT_EQ(p["episodes"], 4);  // 2 rollouts x 2 seeds
    EXPECT_EQ(p["successes"].get<int64_t>(),
              p["seeds"][0]["successes"].get<int64_t>() + p["seeds"][1]["successes"].get<int64_t>());
    EXPECT_EQ(p["seed_success_rate"]["n"], 2);
  }
  // the training seed in each eval file is its checkpoint's
  {
    const auto f = ipress::data::h5::File::open((dir / "eval_oracle_s2.h5").string(), ipress::data::h5::File::Mode::ReadOnly);
    const auto meta = ipress::io::read_checkpoint_meta((dir / "policy_oracle_s2.safetensors").string());
    EXPECT_EQ(f.open_group("data").attr_string("training_seed"), meta.extra.at("seed"));
  }

  r = run_command(base + " --seeds 2 --sweep");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto sweep = statuses(dir);
  for (const auto& [name, status] : sweep) {
    const bool is_new = !two.count(name);
    EXPECT_EQ(status, is_new || name == "wasserstein-report" ? "ran" : "skipped") << name;
  }
  // finetune-ast weak, 2 strategies x 2 seeds trained on it and evaluated, and their main policies
  // at the 3 sweep latencies
  EXPECT_EQ(sweep.size(), two.size() + 1 + 4 + 4 + 2 * 2 * 3);
  EXPECT_TRUE(fs::exists(dir / "ast_click_weak.safetensors"));
  EXPECT_TRUE(fs::exists(dir / "features_click_weak.h5"));
  rep = read_json(dir / "report" / "report.json");
  ASSERT_EQ(rep["policies"].size(), 3u);
  ASSERT_EQ(rep["conditions"].size(), 2u * 3 + 2);
  std::set<std::string> conditions;
  for (const json& c : rep["conditions"]) {
    conditions.insert(c["name"].get<std::string>() + " | " + c["condition"].get<std::string>());
    EXPECT_EQ(c["seeds"].size(), 2u);
    const json& s0 = c["seeds"][0];
    ASSERT_TRUE(s0["audio_latency_ms"].is_number()) << c["condition"];
    ASSERT_TRUE(s0["audio_latency_effective_ms"].is_number()) << c["condition"];
    const double want = s0["audio_latency_ms"], got = s0["audio_latency_effective_ms"];
    EXPECT_GE(got, want - 1e-6) << c["condition"];  // the resampler's lag comes on top, never off
    EXPECT_LT(got, want + 40.0) << c["condition"];
  }
  EXPECT_TRUE(conditions.count("soft-sensor | audio latency 0 ms"));
  EXPECT_TRUE(conditions.count("deep-fusion-embedding | audio latency 300 ms"));
  EXPECT_TRUE(conditions.count("soft-sensor | weaker click detector (1 fine-tuning epoch)"));
  EXPECT_NE(read_json(dir / "run.json")["sweep"], false);
  {  // the sweep's figure: both swept policies in the legend
    std::ifstream f(dir / "report" / "sweep.svg");
    const std::string svg((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    EXPECT_NE(svg.find(">soft-sensor</text>"), std::string::npos);
    EXPECT_NE(svg.find(">deep-fusion-embedding</text>"), std::string::npos);
    EXPECT_NE(svg.find("weaker click detector"), std::string::npos);
  }

  r = run_command(base + " --seeds 2 --sweep");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const auto& [name, status] : statuses(dir)) EXPECT_EQ(status, "skipped") << name;
  r = run_command(base + " --seeds 0");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--seeds must be >= 1"), std::string::npos) << r.output;
}
