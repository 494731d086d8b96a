// `ipress train-policy` for every strategy from `ipress collect` + `pretrain-ast` + `finetune-ast`
// outputs (tiny dataset, tiny encoder, 3 steps each), then `ipress evaluate` of each checkpoint
// (one short rollout): the checkpoints record their AST (hash in the config, path and task in the
// metadata), the feature cache is built once per AST and reused, the AST strategies hear the live
// AST in evaluate (its outputs on a collected demo equal the cached ones); a missing or wrong AST is
// a clear error (exit 1, no output).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "ipress/data/dataset.h"
#include "ipress/data/feature_cache.h"
#include "ipress/diffusion/ast_features.h"
#include "ipress/diffusion/policy.h"
#include "ipress/eval/live_audio_ast.h"
#include "ipress/io/checkpoint.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

namespace fs = std::filesystem;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;
using ipress::testing::TempDir;

TEST(TrainPolicyCli, EveryStrategyTrainsAndEvaluates) {
  TempDir dir;
  auto f = [&](const std::string& n) { return dir.file(n); };
  const std::string bin = ipress_binary();
  auto r = run_command(bin + " collect --image-size 24x32 --episodes 3 --threads 2 --valid-fraction 0.34 --seed 5 --out " +
                       f("demos.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_command(bin + " pretrain-ast --preset ast-tiny --steps 2 --batch 2 --valid-per-class 1 --threads 2 --out " +
                  f("gen.safetensors"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_command(bin + " finetune-ast --data " + f("demos.h5") + " --init " + f("gen.safetensors") + " --out " +
                  f("click.safetensors") + " --epochs 1 --max-steps-per-epoch 2 --batch 2 --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;

  const std::string common = " --data " + f("demos.h5") + " --encoder tiny --steps 3 --batch 4 --threads 2";
  struct Case {
    std::string strategy, ast;
    int64_t low_dim;
  };
  const std::vector<Case> cases = {{"vision-only", "", 0},
                                   {"oracle", "", 1},
                                   {"soft-sensor", "click.safetensors", 1},
                                   {"deep-fusion-logits", "click.safetensors", 1},
                                   {"deep-fusion-embedding", "click.safetensors", 192},
                                   {"generic-embedding", "gen.safetensors", 192}};
  for (const Case& c : cases) {
    const std::string out = f("policy_" + c.strategy + ".safetensors");
    r = run_command(bin + " train-policy" + common + " --strategy " + c.strategy +
                    (c.ast.empty() ? "" : " --ast " + f(c.ast)) + " --out " + out);
    ASSERT_EQ(r.exit_code, 0) << c.strategy << "\n" << r.output;
    if (c.strategy == "deep-fusion-embedding") {  // the logits run built this AST's cache
      EXPECT_NE(r.output.find("reused"), std::string::npos) << r.output;
    }
    const ipress::io::CheckpointMeta meta = ipress::io::read_checkpoint_meta(out);
    const auto cfg = ipress::diffusion::PolicyConfig::from_json(meta.model_config);
    EXPECT_EQ(ipress::diffusion::strategy_name(cfg.strategy), c.strategy);
    EXPECT_EQ(cfg.low_dim, c.low_dim) << c.strategy;
    EXPECT_EQ(meta.extra.at("seed"), "42");  // train-policy's default seed, recorded for reproduction
    EXPECT_EQ(meta.extra.at("batch"), "4");
    EXPECT_EQ(meta.extra.at("threads"), "2");  // --threads 2
    if (!c.ast.empty()) {
      EXPECT_EQ(cfg.feature_hash, ipress::data::file_content_hash(f(c.ast))) << c.strategy;
      EXPECT_EQ(meta.extra.at(ipress::diffusion::kAstPathKey), f(c.ast));
      EXPECT_EQ(meta.extra.at(ipress::diffusion::kAstTaskKey), c.ast == "gen.safetensors" ? "generic" : "click");
    } else {
      EXPECT_TRUE(cfg.feature_hash.empty());
    }
    r = run_command(bin + " evaluate --policy " + out + " --rollouts 1 --threads 1 --time-limit 1 --out " + f("eval_" + c.strategy + ".h5"));
    ASSERT_EQ(r.exit_code, 0) << c.strategy << "\n" << r.output;
    ipress::data::DatasetReader ev(f("eval_" + c.strategy + ".h5"));
    EXPECT_EQ(ev.episodes().size(), 1u);
    EXPECT_EQ(ev.file().open_group("data").attr_string("strategy"), c.strategy);
  }
  EXPECT_TRUE(fs::exists(f("demos.click.features.h5")));
  EXPECT_TRUE(fs::exists(f("demos.gen.features.h5")));
  {
    // what evaluate hears equals what the policy was trained on: the live AST on a collected demo's
    // mic stream (latency one control period, so tick t+1's window is step t's) vs the cache;
    // tolerance 1e-4 as in tests/unit/eval_live_audio_test.cpp
    ipress::data::FeatureCache cache(f("demos.click.features.h5"));
    ipress::data::DatasetReader reader(f("demos.h5"));
    const std::string ep = reader.episodes().at(0);
    const ipress::data::EpisodeRecord rec = reader.load(ep);
    const std::vector<float> emb = cache.embedding(ep), logits = cache.logits(ep);
    ipress::eval::LiveAst live(f("click.safetensors"), 0.1);
    const size_t p = size_t(rec.mic_preroll_samples), hop = size_t(rec.mic_rate_hz / rec.control_rate_hz);
    live.reset(std::vector<float>(rec.mic.begin(), rec.mic.begin() + std::ptrdiff_t(p)));
    double max_diff = 0;
    const size_t T = rec.actions.size();
    for (size_t t = 1; t < T; ++t) {
      live.push(std::vector<float>(rec.mic.begin() + std::ptrdiff_t(p + (t - 1) * hop), rec.mic.begin() + std::ptrdiff_t(p + t * hop)));
      const ipress::eval::LiveAstOutput out = live.compute();
      max_diff = std::max(max_diff, std::abs(double(out.logits.at(0)) - logits[t - 1]));
      for (size_t k = 0; k < out.embedding.size(); ++k)
        max_diff = std::max(max_diff, std::abs(double(out.embedding[k]) - emb[(t - 1) * out.embedding.size() + k]));
    }
    EXPECT_GT(T, 10u);
    EXPECT_LE(max_diff, 1e-4) << "live vs cached AST outputs of " << ep;
    std::printf("live vs cached AST outputs of collected %s (%zu windows): max |diff| %.2e\n", ep.c_str(), T - 1, max_diff);
  }

  // errors: exit 1 with a clear message and no checkpoint
  auto fails = [&](const std::string& cmd, const std::string& what) {
    const auto res = run_command(bin + cmd);
    EXPECT_EQ(res.exit_code, 1) << cmd << "\n" << res.output;
    EXPECT_NE(res.output.find(what), std::string::npos) << cmd << "\n" << res.output;
  };
  const std::string bad = " --out " + f("bad.safetensors");
  fails(" train-policy" + common + " --strategy deep-fusion-logits" + bad, "needs --ast CKPT");
  fails(" train-policy" + common + " --strategy soft-sensor" + bad, "needs --ast CKPT");
  fails(" train-policy" + common + " --strategy deep-fusion-embedding --ast " + f("gen.safetensors") + bad,
        "needs the fine-tuned click detector");
  fails(" train-policy" + common + " --strategy generic-embedding --ast " + f("click.safetensors") + bad,
        "needs the generic (not fine-tuned) AST");
  fails(" train-policy" + common + " --strategy generic-embedding --ast " + f("demos.h5") + bad, "demos.h5");
  EXPECT_FALSE(fs::exists(f("bad.safetensors")));
  // evaluate with another AST than the policy's
  fails(" evaluate --policy " + f("policy_deep-fusion-logits.safetensors") + " --ast " + f("gen.safetensors") +
            " --rollouts 1 --out " + f("bad.h5"),
        "differs from the one");
  // the AST moved: found again with --ast
  fs::rename(f("click.safetensors"), f("click_moved.safetensors"));
  fails(" evaluate --policy " + f("policy_soft-sensor.safetensors") + " --rollouts 1 --out " + f("bad.h5"),
        "pass --ast if it moved");
  EXPECT_FALSE(fs::exists(f("bad.h5")));
  r = run_command(bin + " evaluate --policy " + f("policy_soft-sensor.safetensors") + " --ast " +
                  f("click_moved.safetensors") + " --rollouts 1 --threads 1 --time-limit 1 --out " + f("moved.h5"));
  EXPECT_EQ(r.exit_code, 0) << r.output;
}
