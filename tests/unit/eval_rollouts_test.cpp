// eval/rollouts: the scripted expert through the evaluation loop. References: the expert's own
// demonstrations (sim::run_expert_episode with the same episode seeds, i.e. what `collect` records),
// which must reproduce each rollout's start, press step and peak force exactly (the loop only stops
// earlier, once retracted); the closed-form Beta(1,1)-prior interval for 10/10.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "ipress/ast/click_detector.h"
#include "ipress/base/error.h"
#include "ipress/data/dataset.h"
#include "ipress/data/feature_cache.h"
#include "ipress/diffusion/ast_features.h"
#include "ipress/diffusion/policy.h"
#include "ipress/eval/rollouts.h"
#include "ipress/io/checkpoint.h"
#include "ipress/nn/ast.h"
#include "ipress/nn/linear.h"
#include "ipress/runs/collect.h"
#include "ipress/sim/expert.h"
#include "ipress/sim/sim_cell.h"
#include "support/temp_dir.h"

namespace fs = std::filesystem;
using namespace ipress;

namespace {

using ipress::testing::TempDir;

eval::EvaluateOptions small_options(const std::string& out) {
  eval::EvaluateOptions o;
  o.out = out;
  o.seed = 11;
  o.cell.image_height = 24;
  o.cell.image_width = 32;
  o.progress = false;
  return o;
}

bool same_record(const data::EpisodeRecord& a, const data::EpisodeRecord& b) {
  return a.actions == b.actions && a.wrist_rgb == b.wrist_rgb && a.button_state == b.button_state &&
         a.eef_pos == b.eef_pos && a.mic == b.mic && a.wrench == b.wrench && a.seed == b.seed &&
         a.peak_fz_n == b.peak_fz_n && a.success == b.success && a.press_step == b.press_step &&
         a.policy_input == b.policy_input && a.policy_input_kind == b.policy_input_kind;
}

}  // namespace

TEST(EvalRollouts, ExpertScoresFullMarksAndMatchesItsDemonstrations) {
  TempDir dir;
  auto opt = small_options(dir.file("eval2.h5"));
  opt.rollouts = 10;
  opt.threads = 2;
  opt.video_first = 2;
  const eval::EvaluationSummary s = eval::evaluate_expert(opt);
  EXPECT_EQ(s.rollouts, 10);
  EXPECT_EQ(s.success.successes, 10);
  EXPECT_EQ(s.protective_stops, 0);
  EXPECT_EQ(s.timeouts, 0);
  // posterior Beta(11, 1), CDF x^11: lower = 0.025^(1/11), upper = 0.975^(1/11)
  EXPECT_NEAR(s.success.lower, std::pow(0.025, 1.0 / 11), 1e-9);
  EXPECT_NEAR(s.success.upper, std::pow(0.975, 1.0 / 11), 1e-9);
  ASSERT_TRUE(s.peak_fz.has_value());
  EXPECT_EQ(s.peak_fz->n, 10);

  ASSERT_NO_THROW(data::validate_dataset(opt.out));
  EXPECT_FALSE(fs::exists(opt.out + ".tmp"));
  data::DatasetReader reader(opt.out);
  EXPECT_EQ(reader.info().kind, data::EpisodeKind::Rollouts);
  ASSERT_EQ(reader.episodes().size(), 10u);
  EXPECT_EQ(reader.episodes()[9], "rollout_9");
  EXPECT_EQ(reader.info().env_json, runs::collection_env_json(opt.cell, opt.expert));
  const auto d = reader.file().open_group("data");
  EXPECT_EQ(d.attr_string("policy"), "expert");
  EXPECT_EQ(d.attr_string("strategy"), "expert");
  EXPECT_EQ(d.attr_int("successes"), 10);
  EXPECT_DOUBLE_EQ(d.attr_double("success_rate"), 1.0);
  EXPECT_DOUBLE_EQ(d.attr_double("peak_fz_n_median"), s.peak_fz->median);

  // Each rollout = the expert's demonstration with the same seed (what collect records), cut at
  // the retraction: same start, press step and peak force.
  sim::CellConfig cell = opt.cell;
  sim::SimCell sim_cell(cell);
  for (int i = 0; i < 10; ++i) {
    const std::string name = "rollout_" + std::to_string(i);
    const data::EpisodeMeta m = reader.meta(name);
    EXPECT_TRUE(m.success && m.pressed && m.retracted) << name;
    EXPECT_FALSE(m.protective_stop || m.timeout) << name;
    EXPECT_TRUE(std::isfinite(m.peak_fz_n) && m.peak_fz_n > 0.5 && m.peak_fz_n < cell.protective_stop_force_n)
        << name << " peak " << m.peak_fz_n;
    EXPECT_EQ(m.seed, runs::episode_seed(opt.seed, i));
    EXPECT_EQ(m.image_height, i < 2 ? 24 : 1) << name;  // --video-first 2
    EXPECT_NEAR(reader.episode_group(name).attr_double("time_to_press_s"), m.press_step / 10.0, 1e-12);
    if (i < 3) {  // the reference demonstrations (about 1 s each)
      const data::EpisodeRecord demo = sim::run_expert_episode(sim_cell, opt.expert, m.seed);
      const data::EpisodeRecord roll = reader.load(name);
      EXPECT_EQ(roll.eef_pos.front(), demo.eef_pos.front()) << name;
      EXPECT_EQ(m.press_step, demo.press_step) << name;
      EXPECT_DOUBLE_EQ(m.peak_fz_n, demo.peak_fz_n) << name;
      EXPECT_LE(roll.actions.size(), demo.actions.size()) << name;
    }
  }

  // one thread: the same rollouts (the first 3 of the run above, same seed)
  auto one = small_options(dir.file("eval1.h5"));
  one.rollouts = 3;
  one.threads = 1;
  one.video_first = 2;
  eval::evaluate_expert(one);
  data::DatasetReader r1(one.out);
  for (int i = 0; i < 3; ++i) {
    const std::string name = "rollout_" + std::to_string(i);
    EXPECT_TRUE(same_record(r1.load(name), reader.load(name))) << name;
  }
}

TEST(EvalRollouts, BadInputFailsWithoutOutput) {
  TempDir dir;
  auto opt = small_options(dir.file("e.h5"));
  opt.rollouts = 0;
  try {
    eval::evaluate_expert(opt);
    FAIL() << "rollouts 0 accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--rollouts must be >= 1"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(opt.out));
  opt.rollouts = 1;
  opt.threads = 0;
  EXPECT_THROW(eval::evaluate_expert(opt), Error);
  opt.threads = 1;
  opt.cell.button_type = "no_such_button";
  EXPECT_THROW(eval::evaluate_expert(opt), Error);
  EXPECT_FALSE(fs::exists(opt.out));
  EXPECT_FALSE(fs::exists(opt.out + ".tmp"));

  // a failing policy: its error comes out and no file is left
  auto bad = small_options(dir.file("bad.h5"));
  bad.rollouts = 2;
  struct NanPolicy : cell::Policy {
    std::array<double, 3> act(const cell::Observation&) override { return {std::nan(""), 0, 0}; }
  };
  EXPECT_THROW(eval::evaluate_policy(bad, [](cell::Cell&, int) { return std::make_unique<NanPolicy>(); }), Error);
  EXPECT_FALSE(fs::exists(bad.out));
  EXPECT_FALSE(fs::exists(bad.out + ".tmp"));

  // an existing output is kept unless overwrite
  { std::ofstream(dir.file("exists.h5")) << "keep"; }
  auto ex = small_options(dir.file("exists.h5"));
  ex.rollouts = 1;
  try {
    eval::evaluate_expert(ex);
    FAIL() << "existing output overwritten";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("already exists"), std::string::npos) << e.what();
  }
  EXPECT_EQ(fs::file_size(dir.file("exists.h5")), 4u);
}

namespace {

// A small untrained policy checkpoint (16x16 frames, tiny encoder) as train-policy would write it.
// With `ast` (and `ast_dim` its feature size) the checkpoint records that AST's hash and path.
std::string save_policy(const std::string& path, diffusion::Strategy strategy, const std::string& ast = "",
                        int64_t ast_dim = 1) {
  diffusion::PolicyConfig c =
      diffusion::preset_config("quick", strategy, 16, 16, diffusion::strategy_uses_features(strategy) ? ast_dim : 0);
  if (!ast.empty()) c.feature_hash = data::file_content_hash(ast);
  c.encoder = "tiny";
  c.feature_dim = 8;
  c.down_dims = {8, 16};
  c.step_embed_dim = 16;
  c.num_inference_steps = 2;
  Generator gen(7);
  diffusion::DiffusionPolicy policy(c, gen);
  diffusion::LinearNormalizer low;
  if (c.low_dim > 0) low = diffusion::LinearNormalizer(std::vector<float>(c.low_dim, 2.0f), std::vector<float>(c.low_dim, -1.0f));
  policy.set_normalizers(diffusion::LinearNormalizer({100.0f, 100.0f, 100.0f}, {0.0f, 0.0f, 0.0f}), low);
  io::CheckpointMeta meta;
  meta.model_type = diffusion::kPolicyModelType;
  meta.model_config = c.to_json();
  if (!ast.empty()) meta.extra[diffusion::kAstPathKey] = ast;
  io::save_checkpoint(path, policy, meta);
  return path;
}

}  // namespace

TEST(EvalRollouts, TrainedPolicyCheckpointRunsDeterministically) {
  TempDir dir;
  const std::string ckpt = save_policy(dir.file("policy_vision.safetensors"), diffusion::Strategy::VisionOnly);
  auto opt = small_options(dir.file("two.h5"));
  opt.rollouts = 2;
  opt.threads = 2;
  opt.expert.rollout.time_limit_s = 1.5;  // an untrained policy: short episodes
  const eval::EvaluationSummary s = eval::evaluate_checkpoint(opt, ckpt);
  EXPECT_EQ(s.rollouts, 2);
  ASSERT_NO_THROW(data::validate_dataset(opt.out));
  data::DatasetReader two(opt.out);
  const auto d = two.file().open_group("data");
  EXPECT_EQ(d.attr_string("policy"), "policy_vision");
  EXPECT_EQ(d.attr_string("strategy"), "vision-only");
  int64_t successes = 0;
  for (const auto& name : two.episodes()) {
    const data::EpisodeMeta m = two.meta(name);
    successes += m.success ? 1 : 0;
    EXPECT_EQ(m.image_height, 16);
    EXPECT_TRUE(m.success || m.timeout || m.protective_stop) << name;
    for (const auto& a : two.load(name).actions)
      for (float v : a) EXPECT_TRUE(std::isfinite(v));
  }
  EXPECT_EQ(d.attr_int("successes"), successes);

  opt.out = dir.file("one.h5");
  opt.threads = 1;
  eval::evaluate_checkpoint(opt, ckpt);
  data::DatasetReader one(opt.out);
  for (const auto& name : one.episodes()) EXPECT_TRUE(same_record(one.load(name), two.load(name))) << name;
}

TEST(EvalRollouts, CheckpointErrors) {
  TempDir dir;
  auto opt = small_options(dir.file("e.h5"));
  opt.rollouts = 1;
  auto message = [&](const std::string& path) {
    try {
      eval::evaluate_checkpoint(opt, path);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(dir.file("missing.safetensors")).find("policy checkpoint not found"), std::string::npos);
  Generator gen(1);
  nn::Linear lin(3, 2, gen);
  io::CheckpointMeta meta;
  meta.model_type = "linear";
  io::save_checkpoint(dir.file("linear.safetensors"), lin, meta);
  EXPECT_NE(message(dir.file("linear.safetensors")).find("not a policy"), std::string::npos);
  const std::string soft = save_policy(dir.file("policy_soft.safetensors"), diffusion::Strategy::SoftSensor);
  const std::string m = message(soft);
  EXPECT_NE(m.find("soft-sensor policy is missing its AST"), std::string::npos) << m;
  // an AST that is not a click detector (generic task, 3 classes)
  nn::AST generic(nn::ast_preset("ast-tiny", 298, 128, 3), gen);
  ast::save_ast_checkpoint(dir.file("generic.safetensors"), generic, {}, "generic", {"a", "b", "c"}, 0);
  try {
    eval::evaluate_checkpoint(opt, soft, dir.file("generic.safetensors"));
    FAIL() << "generic AST accepted as click detector";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("needs the fine-tuned click detector"), std::string::npos) << e.what();
  }
  const std::string logits = save_policy(dir.file("policy_logits.safetensors"), diffusion::Strategy::DeepFusionLogits);
  EXPECT_NE(message(logits).find("deep-fusion-logits policy is missing its AST"), std::string::npos) << message(logits);
  // the recorded AST: moved away -> not found (say --ast); replaced by another -> hash differs
  nn::AST click(nn::ast_preset("ast-tiny", 298, 128, 1), gen);
  ast::save_ast_checkpoint(dir.file("click.safetensors"), click, {}, "click", {"pressed"}, 0);
  const std::string rec =
      save_policy(dir.file("policy_rec.safetensors"), diffusion::Strategy::DeepFusionLogits, dir.file("click.safetensors"));
  fs::rename(dir.file("click.safetensors"), dir.file("moved.safetensors"));
  std::string e = message(rec);
  EXPECT_NE(e.find("AST checkpoint not found"), std::string::npos) << e;
  EXPECT_NE(e.find("pass --ast if it moved"), std::string::npos) << e;
  nn::AST other(nn::ast_preset("ast-tiny", 298, 128, 1), gen);
  ast::save_ast_checkpoint(dir.file("click.safetensors"), other, {}, "click", {"pressed"}, 0);
  e = message(rec);
  EXPECT_NE(e.find("differs from the one"), std::string::npos) << e;
  // a generic AST given for the generic-embedding policy of the wrong feature size
  const std::string gemb = save_policy(dir.file("policy_gen.safetensors"), diffusion::Strategy::GenericEmbedding, "", 7);
  try {
    eval::evaluate_checkpoint(opt, gemb, dir.file("generic.safetensors"));
    FAIL() << "embedding size mismatch accepted";
  } catch (const Error& err) {
    EXPECT_NE(std::string(err.what()).find("embedding of 192 values"), std::string::npos) << err.what();
  }
  EXPECT_FALSE(fs::exists(opt.out));
}

// The AST-feature strategies hear the live AST: its recorded path is found without --ast, a moved
// copy is accepted with --ast (same hash), and the run is deterministic.
TEST(EvalRollouts, AstFeaturePoliciesUseTheLiveAst) {
  TempDir dir;
  Generator gen(5);
  nn::AST click(nn::ast_preset("ast-tiny", 298, 128, 1), gen);
  ast::save_ast_checkpoint(dir.file("click.safetensors"), click, {}, "click", {"pressed"}, 0);
  nn::AST generic(nn::ast_preset("ast-tiny", 298, 128, 3), gen);
  ast::save_ast_checkpoint(dir.file("gen.safetensors"), generic, {}, "generic", {"a", "b", "c"}, 0);
  auto opt = small_options(dir.file("e.h5"));
  opt.rollouts = 1;
  opt.expert.rollout.time_limit_s = 0.5;
  struct Case {
    diffusion::Strategy s;
    std::string ast;
    int64_t dim;
  };
  for (const Case& c : {Case{diffusion::Strategy::DeepFusionLogits, "click.safetensors", 1},
                        Case{diffusion::Strategy::DeepFusionEmbedding, "click.safetensors", 192},
                        Case{diffusion::Strategy::GenericEmbedding, "gen.safetensors", 192}}) {
    const std::string name = diffusion::strategy_name(c.s);
    const std::string ckpt = save_policy(dir.file(name + ".safetensors"), c.s, dir.file(c.ast), c.dim);
    opt.out = dir.file(name + ".h5");
    const eval::EvaluationSummary s = eval::evaluate_checkpoint(opt, ckpt);
    EXPECT_EQ(s.rollouts, 1) << name;
    ASSERT_NO_THROW(data::validate_dataset(opt.out));
    data::DatasetReader r(opt.out);
    EXPECT_EQ(r.file().open_group("data").attr_string("strategy"), name);
    const data::EpisodeRecord rec = r.load("rollout_0");
    EXPECT_EQ(rec.actions.size(), 5u);
    // what the policy received is recorded: the live AST's logits or embedding at each step
    EXPECT_EQ(rec.policy_input_dim, c.dim) << name;
    EXPECT_EQ(rec.policy_input_kind, c.dim == 1 ? "logits" : "embedding") << name;
    ASSERT_EQ(rec.policy_input.size(), 5u * static_cast<size_t>(c.dim)) << name;
    for (float v : rec.policy_input) EXPECT_TRUE(std::isfinite(v)) << name;
  }
  fs::copy_file(dir.file("click.safetensors"), dir.file("copy.safetensors"));
  const std::string ckpt = dir.file("deep-fusion-logits.safetensors");
  opt.out = dir.file("moved.h5");
  eval::evaluate_checkpoint(opt, ckpt, dir.file("copy.safetensors"));
  data::DatasetReader a(dir.file("deep-fusion-logits.h5")), b(opt.out);
  EXPECT_TRUE(same_record(a.load("rollout_0"), b.load("rollout_0")));
}

TEST(EvalRollouts, SoftSensorPolicyHearsTheClickDetector) {
  TempDir dir;
  const std::string ckpt = save_policy(dir.file("policy_soft.safetensors"), diffusion::Strategy::SoftSensor);
  Generator gen(3);
  nn::AST click(nn::ast_preset("ast-tiny", 298, 128, 1), gen);
  ast::save_ast_checkpoint(dir.file("click.safetensors"), click, {}, "click", {"pressed"}, 0);
  auto opt = small_options(dir.file("soft.h5"));
  opt.rollouts = 1;
  opt.expert.rollout.time_limit_s = 0.5;
  const eval::EvaluationSummary s = eval::evaluate_checkpoint(opt, ckpt, dir.file("click.safetensors"));
  EXPECT_EQ(s.rollouts, 1);
  ASSERT_NO_THROW(data::validate_dataset(opt.out));
  data::DatasetReader r(opt.out);
  EXPECT_EQ(r.file().open_group("data").attr_string("strategy"), "soft-sensor");
  const data::EpisodeRecord rec = r.load("rollout_0");
  EXPECT_EQ(rec.actions.size(), 5u);
  // the detector's 0/1 decisions, one per step, in place of the instrumented state
  EXPECT_EQ(rec.policy_input_kind, "predicted_state");
  ASSERT_EQ(rec.policy_input.size(), 5u);
  for (float v : rec.policy_input) EXPECT_TRUE(v == 0.0f || v == 1.0f) << v;
}

TEST(EvalRollouts, PolicyInputIsWhatThePolicyReceived) {
  TempDir dir;
  auto opt = small_options(dir.file("oracle.h5"));
  opt.rollouts = 2;
  opt.expert.rollout.time_limit_s = 1.0;
  // the oracle receives the instrumented state itself: the recorded input equals obs/button_state
  eval::evaluate_checkpoint(opt, save_policy(dir.file("oracle.safetensors"), diffusion::Strategy::Oracle));
  data::DatasetReader oracle(opt.out);
  for (const auto& name : oracle.episodes()) {
    const data::EpisodeRecord rec = oracle.load(name);
    EXPECT_EQ(rec.policy_input_kind, "button_state") << name;
    ASSERT_EQ(rec.policy_input_dim, 1) << name;
    ASSERT_EQ(rec.policy_input.size(), rec.button_state.size()) << name;
    for (size_t t = 0; t < rec.button_state.size(); ++t)
      EXPECT_EQ(rec.policy_input[t], static_cast<float>(rec.button_state[t])) << name << " step " << t;
  }
  // vision-only receives nothing besides the image: no obs/policy_input
  opt.out = dir.file("vision.h5");
  eval::evaluate_checkpoint(opt, save_policy(dir.file("vision.safetensors"), diffusion::Strategy::VisionOnly));
  data::DatasetReader vision(opt.out);
  EXPECT_FALSE(vision.episode_group("rollout_0").is_dataset("obs/policy_input"));
  EXPECT_EQ(vision.load("rollout_0").policy_input_dim, 0);
}

TEST(EvalRollouts, SamplerOverrides) {
  TempDir dir;
  const std::string ckpt = save_policy(dir.file("policy_sampler.safetensors"), diffusion::Strategy::VisionOnly);
  auto opt = small_options(dir.file("ddim2.h5"));
  opt.rollouts = 1;
  opt.threads = 1;
  opt.expert.rollout.time_limit_s = 0.5;
  eval::evaluate_checkpoint(opt, ckpt);  // the checkpoint's DDIM-2
  auto run = [&](const std::string& name, int64_t steps, bool ddpm) {
    opt.out = dir.file(name);
    opt.inference_steps = steps;
    opt.ddpm = ddpm;
    eval::evaluate_checkpoint(opt, ckpt);
    data::DatasetReader r(opt.out);
    return r.load(r.episodes().at(0)).actions;
  };
  data::DatasetReader base(dir.file("ddim2.h5"));
  const auto ddim2 = base.load(base.episodes().at(0)).actions;
  EXPECT_EQ(run("ddim2_again.h5", 2, false), ddim2);  // K = the checkpoint's: the same rollout
  const auto ddim5 = run("ddim5.h5", 5, false);
  const auto ddpm = run("ddpm.h5", 0, true);
  EXPECT_NE(ddim5, ddim2);
  EXPECT_NE(ddpm, ddim2);
  for (const auto& a : ddpm)
    for (float v : a) EXPECT_TRUE(std::isfinite(v));
  opt.out = dir.file("bad.h5");
  opt.inference_steps = -1;
  opt.ddpm = false;
  EXPECT_THROW(eval::evaluate_checkpoint(opt, ckpt), Error);
  opt.inference_steps = 4;
  opt.ddpm = true;
  EXPECT_THROW(eval::evaluate_checkpoint(opt, ckpt), Error);
  EXPECT_FALSE(std::filesystem::exists(opt.out));
}
