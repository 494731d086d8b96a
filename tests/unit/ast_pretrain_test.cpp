// ast/ast_pretrain.h: average precision against hand-computed values (sklearn's definition), and
// a two-step multi-label pretraining whose report and checkpoint say what it trained on.
#include "ipress/ast/ast_pretrain.h"

#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "ipress/ast/click_detector.h"
#include "ipress/ast/corpus.h"
#include "ipress/base/error.h"
#include "support/temp_dir.h"

using namespace ipress;
using namespace ipress::audio;
using namespace ipress::ast;

TEST(Pretrain, AveragePrecisionMatchesItsDefinition) {
  // ranked: + - + -  -> (1/1 + 2/3) / 2
  EXPECT_NEAR(average_precision({0.9f, 0.8f, 0.7f, 0.6f}, {true, false, true, false}), (1.0 + 2.0 / 3.0) / 2, 1e-12);
  // order of the input does not matter, only the ranking: - + - + ranked as + + - -
  EXPECT_NEAR(average_precision({0.1f, 0.9f, 0.2f, 0.8f}, {false, true, false, true}), 1.0, 1e-12);
  // worst ranking of 1 positive in 4: precision 1/4
  EXPECT_NEAR(average_precision({0.9f, 0.8f, 0.7f, 0.1f}, {false, false, false, true}), 0.25, 1e-12);
  // a tie of a positive and a negative at the top counts as one threshold: precision 1/2 there,
  // then the second positive at rank 3: 2/3 -> (1/2 + 2/3) / 2 (sklearn: 0.58333...)
  EXPECT_NEAR(average_precision({0.9f, 0.9f, 0.5f}, {true, false, true}), (0.5 + 2.0 / 3.0) / 2, 1e-12);
  EXPECT_EQ(average_precision({0.5f, 0.2f}, {false, false}), -1.0);  // no positives
  EXPECT_THROW(average_precision({0.5f}, {true, false}), Error);
}

TEST(Pretrain, MixturesTrainMultiLabelAndSayItInTheReportAndCheckpoint) {
  ipress::testing::TempDir dir;
  PretrainOptions o;
  o.preset = "ast-tiny";
  o.out = dir.file("gen.safetensors");
  o.steps = 2;
  o.batch = 2;
  o.valid_per_class = 1;
  o.threads = 2;
  o.quiet = true;
  o.mix_probability = 0.5;
  const PretrainReport r = pretrain_ast(o);
  const int64_t nc = static_cast<int64_t>(corpus_classes().size());
  EXPECT_EQ(r.mixture_clips, nc);
  EXPECT_GT(r.mixture_map, 0.0);
  EXPECT_LE(r.mixture_map, 1.0);
  std::ifstream f(dir.file("gen.json"));
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j.at("mix_probability").get<double>(), 0.5);
  EXPECT_EQ(j.at("heldout_mixture_map").at("clips").get<int64_t>(), nc);
  const AstCheckpoint ck = load_ast_checkpoint(o.out);
  EXPECT_EQ(ck.task, "generic");
  EXPECT_EQ(ck.meta.extra.at("pretrain.mix_probability").substr(0, 3), "0.5");
  EXPECT_EQ(ck.meta.extra.at("pretrain.spec_augment"), "0,0");  // the procedural corpus's default

  // Single-label training reports no mixture figures.
  o.mix_probability = 0;
  o.out = dir.file("single.safetensors");
  const PretrainReport s = pretrain_ast(o);
  EXPECT_EQ(s.mixture_clips, 0);
  EXPECT_EQ(load_ast_checkpoint(o.out).meta.extra.at("pretrain.mix_probability"), "0");

  o.time_mask = 30;
  o.out = dir.file("masked.safetensors");
  pretrain_ast(o);
  EXPECT_EQ(load_ast_checkpoint(o.out).meta.extra.at("pretrain.spec_augment"), "0,30");
  o.time_mask = 400;
  EXPECT_THROW(pretrain_ast(o), Error);
  o.time_mask = -1;
  o.mix_probability = 1.5;
  EXPECT_THROW(pretrain_ast(o), Error);  // not silently "always"
}
