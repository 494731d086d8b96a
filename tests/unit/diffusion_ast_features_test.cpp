// diffusion/ast_features.h: which AST each strategy needs (tasks written by pretrain-ast /
// finetune-ast), clear errors for a missing or wrong AST, and the cache-backed FeatureSource
// (values equal to the feature cache's own arrays, default cache path reused by later calls).
#include "ipress/diffusion/ast_features.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "ipress/ast/click_detector.h"
#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/data/feature_cache.h"
#include "unit/click_test_data.h"

using namespace ipress;
using namespace ipress::diffusion;
using testing_support::ClickTempDir;

namespace {

void write_ast(const std::string& path, const std::string& task, int64_t classes, uint64_t seed) {
  Generator g(seed);
  nn::AST m(nn::ast_preset("ast-tiny", 298, 128, classes), g);
  audio::NormStats s;
  s.mean = -6.0f;
  s.std = 3.0f;
  std::vector<std::string> names;
  for (int64_t i = 0; i < classes; ++i) names.push_back(classes == 1 ? "pressed" : "c" + std::to_string(i));
  ast::save_ast_checkpoint(path, m, s, task, names, 0, {{"click.threshold", "0.5"}});
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(AstFeatures, StrategyNeeds) {
  EXPECT_EQ(ast_feature_kind(Strategy::GenericEmbedding), AstFeatureKind::Embedding);
  EXPECT_EQ(ast_feature_kind(Strategy::DeepFusionEmbedding), AstFeatureKind::Embedding);
  EXPECT_EQ(ast_feature_kind(Strategy::DeepFusionLogits), AstFeatureKind::Logits);
  EXPECT_EQ(ast_feature_kind(Strategy::SoftSensor), AstFeatureKind::None);
  EXPECT_EQ(ast_feature_kind(Strategy::Oracle), AstFeatureKind::None);
  EXPECT_EQ(required_ast_task(Strategy::GenericEmbedding), "generic");
  EXPECT_EQ(required_ast_task(Strategy::DeepFusionLogits), "click");
  EXPECT_EQ(required_ast_task(Strategy::DeepFusionEmbedding), "click");
  EXPECT_EQ(required_ast_task(Strategy::SoftSensor), "click");
  EXPECT_EQ(required_ast_task(Strategy::VisionOnly), "");
  EXPECT_EQ(required_ast_task(Strategy::Oracle), "");
  EXPECT_NO_THROW(check_ast_task(Strategy::DeepFusionLogits, "click", "a"));
  EXPECT_NO_THROW(check_ast_task(Strategy::VisionOnly, "generic", "a"));
  const std::string e1 = error_of([] { check_ast_task(Strategy::DeepFusionEmbedding, "generic", "gen.safetensors"); });
  EXPECT_NE(e1.find("needs the fine-tuned click detector"), std::string::npos) << e1;
  EXPECT_NE(e1.find("not fine-tuned"), std::string::npos) << e1;
  const std::string e2 = error_of([] { check_ast_task(Strategy::GenericEmbedding, "click", "click.safetensors"); });
  EXPECT_NE(e2.find("needs the generic (not fine-tuned) AST"), std::string::npos) << e2;
}

TEST(AstFeatures, BindBuildsAndReusesTheCache) {
  ClickTempDir dir("astfeat");
  const std::string data = dir.file("demos.h5"), click = dir.file("click.safetensors"), gen = dir.file("gen.safetensors");
  testing_support::write_click_dataset(data, 2);
  write_ast(click, "click", 1, 1);
  write_ast(gen, "generic", 3, 2);
  const std::string out = dir.file("policy.safetensors");

  AstBinding b = bind_ast(Strategy::DeepFusionLogits, click, data, out, "", 1, true);
  EXPECT_EQ(b.hash, data::file_content_hash(click));
  EXPECT_EQ(b.task, "click");
  EXPECT_EQ(b.cache_path, dir.file("demos.click.features.h5"));
  ASSERT_TRUE(b.features);
  EXPECT_EQ(b.features->dim(), 1);
  EXPECT_EQ(b.features->hash(), b.hash);
  data::FeatureCache cache(b.cache_path);
  for (const auto& ep : cache.episodes()) {
    const std::vector<float> l = cache.logits(ep);
    for (int64_t t = 0; t < cache.num_steps(ep); ++t) EXPECT_EQ(b.features->features(ep, t), std::vector<float>{l[t]});
    EXPECT_THROW(b.features->features(ep, cache.num_steps(ep)), Error);
  }
  EXPECT_THROW(b.features->features("demo_99", 0), Error);
  // the embedding strategy of the same AST reuses the cache file (not rebuilt)
  const auto mtime = std::filesystem::last_write_time(b.cache_path);
  AstBinding e = bind_ast(Strategy::DeepFusionEmbedding, click, data, out, "", 1, true);
  EXPECT_EQ(std::filesystem::last_write_time(b.cache_path), mtime);
  EXPECT_EQ(e.features->dim(), 192);
  const std::vector<float> emb = cache.embedding(cache.episodes()[0]);
  EXPECT_EQ(e.features->features(cache.episodes()[0], 1), std::vector<float>(emb.begin() + 192, emb.begin() + 384));
  // generic-embedding: the generic AST, its own cache at an explicit path
  AstBinding g = bind_ast(Strategy::GenericEmbedding, gen, data, out, dir.file("g.h5"), 1, true);
  EXPECT_EQ(g.features->dim(), 192);
  EXPECT_EQ(g.task, "generic");
  EXPECT_TRUE(std::filesystem::exists(dir.file("g.h5")));
  // soft-sensor: the click detector is recorded, no features are read
  AstBinding s = bind_ast(Strategy::SoftSensor, click, data, out, "", 1, true);
  EXPECT_FALSE(s.features);
  EXPECT_TRUE(s.cache_path.empty());
  EXPECT_EQ(s.hash, b.hash);
  EXPECT_FALSE(bind_ast(Strategy::VisionOnly, "", data, out).features);

  // errors
  std::string m = error_of([&] { bind_ast(Strategy::DeepFusionLogits, "", data, out); });
  EXPECT_NE(m.find("needs --ast CKPT"), std::string::npos) << m;
  m = error_of([&] { bind_ast(Strategy::SoftSensor, "", data, out); });
  EXPECT_NE(m.find("needs --ast CKPT"), std::string::npos) << m;
  m = error_of([&] { bind_ast(Strategy::DeepFusionEmbedding, gen, data, out, "", 1, true); });
  EXPECT_NE(m.find("not fine-tuned"), std::string::npos) << m;
  m = error_of([&] { bind_ast(Strategy::GenericEmbedding, click, data, out, "", 1, true); });
  EXPECT_NE(m.find("click detector"), std::string::npos) << m;
  m = error_of([&] { bind_ast(Strategy::DeepFusionLogits, dir.file("nope.safetensors"), data, out); });
  EXPECT_NE(m.find("not found"), std::string::npos) << m;
  m = error_of([&] { CachedAstFeatures bad(data, AstFeatureKind::Logits); });
  EXPECT_NE(m.find("not an ipress feature cache"), std::string::npos) << m;
}
