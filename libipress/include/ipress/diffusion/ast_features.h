#pragma once
// The AST side of the integration strategies (DESIGN.md 7), shared by train-policy and evaluate:
//   generic-embedding      the generic AST's pooled embedding (D floats per step)    needs task "generic"
//   deep-fusion-embedding  the click detector's pooled embedding (D floats)          needs task "click"
//   deep-fusion-logits     the click detector's logits (C floats; 1 for finetune-ast) needs task "click"
//   soft-sensor            trained on the true button state; at inference the click detector's
//                          predicted state (sigmoid(logit) >= click.threshold)        needs task "click"
//   vision-only, oracle    no AST.
// Task = the "ast.task" metadata pretrain-ast ("generic") and finetune-ast ("click") write
// (ast/click_detector.h). The AST is frozen: training reads its outputs from the feature cache
// (data/feature_cache.h) through CachedAstFeatures; evaluation recomputes them live
// (eval/live_audio_ast.h). Policy checkpoints record the AST's content hash (PolicyConfig::
// feature_hash, data::file_content_hash) and, in the checkpoint metadata, its path and task
// (kAstPathKey, kAstTaskKey) so that evaluate can find and verify it.
// Errors (ipress::Error): a strategy needing an AST without one, an AST of the wrong task, a cache
// of another AST / task, a step outside an episode of the cache.
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "ipress/diffusion/policy.h"

namespace ipress::diffusion {

enum class AstFeatureKind { None, Embedding, Logits };

/// Embedding for generic-embedding / deep-fusion-embedding, Logits for deep-fusion-logits, None otherwise.
AstFeatureKind ast_feature_kind(Strategy s);
/// The AST task a strategy needs: "generic", "click", or "" (no AST).
std::string required_ast_task(Strategy s);
/// Throws unless an AST of `task` (from checkpoint `ast_path`) suits strategy s; the message says
/// which command makes the right one.
void check_ast_task(Strategy s, const std::string& task, const std::string& ast_path);

/// Checkpoint metadata keys (io::CheckpointMeta::extra) of a policy's AST.
constexpr const char* kAstPathKey = "ast_path";
constexpr const char* kAstTaskKey = "ast_task";
constexpr const char* kAstHashKey = "ast_hash";

/// FeatureSource over a feature cache file: every episode's embedding or logits read once into
/// memory. hash() is the cache's ast_hash.
class CachedAstFeatures : public FeatureSource {
 public:
  /// kind must be Embedding or Logits (pooling: which embedding, ignored for logits); throws if
  /// the file is not a feature cache or lacks that embedding.
  CachedAstFeatures(const std::string& cache_path, AstFeatureKind kind, nn::AstPooling pooling = nn::AstPooling::Cls);
  int64_t dim() const override { return dim_; }
  std::vector<float> features(const std::string& episode, int64_t step) const override;
  std::string hash() const override { return hash_; }
  const std::string& task() const { return task_; }

 private:
  std::string path_, hash_, task_;
  int64_t dim_ = 0;
  std::map<std::string, std::vector<float>> rows_;  // per episode (T, dim)
};

/// The default cache next to a policy: <dir of out>/<data stem>.<ast stem>.features.h5, so the
/// strategies trained from one dataset and one AST share it.
std::string default_feature_cache_path(const std::string& out_path, const std::string& data_path,
                                       const std::string& ast_path);

/// What train-policy needs of the AST for a strategy: the checked AST, its cache (built or reused
/// via ast::ensure_feature_cache when the strategy reads features) and the source over it.
struct AstBinding {
  std::string path, hash, task;
  std::string cache_path;                  // empty when the strategy reads no features
  std::unique_ptr<CachedAstFeatures> features;  // null for soft-sensor
};
/// Throws for a missing / unsuitable AST (see check_ast_task). cache_path "" = the default.
/// pooling: the embedding the features source reads (embedding strategies only).
AstBinding bind_ast(Strategy s, const std::string& ast_path, const std::string& data_path, const std::string& out_path,
                    const std::string& cache_path = "", int threads = 0, bool quiet = false,
                    nn::AstPooling pooling = nn::AstPooling::Cls);

}  // namespace ipress::diffusion
