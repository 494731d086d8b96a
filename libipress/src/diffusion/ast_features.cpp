#include "ipress/diffusion/ast_features.h"


#include <filesystem>

#include "ipress/ast/features.h"
#include "ipress/base/error.h"
#include "ipress/data/feature_cache.h"
#include "ipress/io/checkpoint.h"

namespace ipress::diffusion {

AstFeatureKind ast_feature_kind(Strategy s) {
  switch (s) {
    case Strategy::GenericEmbedding:
    case Strategy::DeepFusionEmbedding:
      return AstFeatureKind::Embedding;
    case Strategy::DeepFusionLogits:
      return AstFeatureKind::Logits;
    default:
      return AstFeatureKind::None;
  }
}

std::string required_ast_task(Strategy s) {
  switch (s) {
    case Strategy::GenericEmbedding:
      return "generic";
    case Strategy::DeepFusionEmbedding:
    case Strategy::DeepFusionLogits:
    case Strategy::SoftSensor:
      return "click";
    default:
      return "";
  }
}

void check_ast_task(Strategy s, const std::string& task, const std::string& ast_path) {
  const std::string need = required_ast_task(s);
  if (need.empty() || task == need) return;
  const std::string name = strategy_name(s);
  if (need == "generic")
    throw Error("strategy " + name + " needs the generic (not fine-tuned) AST from `ipress pretrain-ast`, but " +
                ast_path + " is an AST of task '" + task + "'" +
                (task == "click" ? " (the fine-tuned click detector)" : ""));
  throw Error("strategy " + name + " needs the fine-tuned click detector from `ipress finetune-ast`, but " + ast_path +
              " is an AST of task '" + task + "'" + (task == "generic" ? " (the generic, not fine-tuned AST)" : ""));
}

CachedAstFeatures::CachedAstFeatures(const std::string& cache_path, AstFeatureKind kind, nn::AstPooling pooling)
    : path_(cache_path) {
  if (kind == AstFeatureKind::None) throw Error("CachedAstFeatures: kind must be Embedding or Logits");
  data::FeatureCache cache(cache_path);
  hash_ = cache.ast_hash();
  task_ = cache.ast_task();
  dim_ = kind == AstFeatureKind::Embedding ? cache.embedding_dim() : cache.num_classes();
  for (const auto& ep : cache.episodes()) {
    std::vector<float> v = kind == AstFeatureKind::Embedding ? cache.embedding(ep, pooling) : cache.logits(ep);
    if (dim_ <= 0 || int64_t(v.size()) % dim_ != 0)
      throw Error(cache_path + ": episode " + ep + " holds " + std::to_string(v.size()) + " values, not rows of " +
                  std::to_string(dim_));
    rows_.emplace(ep, std::move(v));
  }
}

std::vector<float> CachedAstFeatures::features(const std::string& episode, int64_t step) const {
  auto it = rows_.find(episode);
  if (it == rows_.end()) throw Error(path_ + ": no episode '" + episode + "' in the feature cache");
  const int64_t n = int64_t(it->second.size()) / dim_;
  if (step < 0 || step >= n)
    throw Error(path_ + ": step " + std::to_string(step) + " outside episode " + episode + " (" + std::to_string(n) +
                " steps) of the feature cache");
  const auto b = it->second.begin() + step * dim_;
  return std::vector<float>(b, b + dim_);
}

std::string default_feature_cache_path(const std::string& out_path, const std::string& data_path,
                                       const std::string& ast_path) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(out_path).parent_path();
  const std::string name = fs::path(data_path).stem().string() + "." + fs::path(ast_path).stem().string() + ".features.h5";
  return (dir / name).string();
}

AstBinding bind_ast(Strategy s, const std::string& ast_path, const std::string& data_path, const std::string& out_path,
                    const std::string& cache_path, int threads, bool quiet, nn::AstPooling pooling) {
  AstBinding b;
  const std::string need = required_ast_task(s);
  if (need.empty()) return b;
  const std::string what = need == "generic" ? "the generic AST (`ipress pretrain-ast`)"
                                             : "the click detector (`ipress finetune-ast`)";
  if (ast_path.empty()) throw Error("strategy " + strategy_name(s) + " needs --ast CKPT: " + what);
  std::error_code ec;
  if (!std::filesystem::exists(ast_path, ec)) throw Error(ast_path + ": AST checkpoint not found");
  const io::CheckpointMeta meta = io::read_checkpoint_meta(ast_path);
  if (meta.model_type != "ast")
    throw Error(ast_path + ": holds a '" + meta.model_type + "' checkpoint, not an AST (strategy " + strategy_name(s) +
                " needs " + what + ")");
  auto it = meta.extra.find("ast.task");
  b.task = it == meta.extra.end() ? "" : it->second;
  check_ast_task(s, b.task, ast_path);
  b.path = ast_path;
  b.hash = data::file_content_hash(ast_path);
  const AstFeatureKind kind = ast_feature_kind(s);
  if (kind == AstFeatureKind::None) return b;
  ast::FeatureCacheOptions fo;
  fo.data = data_path;
  fo.ast = ast_path;
  fo.out = cache_path.empty() ? default_feature_cache_path(out_path, data_path, ast_path) : cache_path;
  fo.threads = threads;
  fo.quiet = quiet;
  ast::ensure_feature_cache(fo);
  b.cache_path = fo.out;
  b.features = std::make_unique<CachedAstFeatures>(fo.out, kind, pooling);
  if (b.features->hash() != b.hash)
    throw Error(fo.out + ": feature cache of AST " + b.features->hash() + ", not of " + ast_path + " (" + b.hash + ")");
  return b;
}

}  // namespace ipress::diffusion
