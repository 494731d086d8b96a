#pragma once
// Cached AST features of an episode file: the file format, its writer and its reader (built by
// ast::ensure_feature_cache, ast/features.h, for `ipress features` and train-policy): the AST is frozen during policy training, so its outputs
// for the 3-s window ending at each step (data/audio_windows.h) are computed once.
// File layout (HDF5):
//   /            attrs kind "ast_features", ast_hash ("fnv1a64:<16 hex>", of the checkpoint's bytes),
//                ast_path, ast_task ("generic" | "click"), dataset_path, dataset_total (sum of T),
//                dataset_episodes (list), embedding_dim D, num_classes C, threshold, ipress_version,
//                format_version (2; caches without it are format 1, without embedding_patch_max)
//   /data/<ep>/embedding        (T, D) float32   pooled AST embedding (nn::AstPooling::Cls)
//              embedding_patch_max (T, D) float32 max over the patch tokens (AstPooling::PatchMax)
//              logits           (T, C) float32
//              predicted_state  (T,)   uint8     click: sigmoid(logit) >= threshold; generic: 0
//              predicted_class  (T,)   int64     argmax of the logits (0 for a one-logit head)
// A cache is VALID for (dataset, checkpoint) when its ast_hash equals the checkpoint's current
// content hash, its dataset_total / dataset_episodes equal the dataset's and its format is the
// current one (feature_cache_valid).
// Errors (ipress::Error): opening a file that is not a feature cache, unknown episode.
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/nn/ast.h"

namespace ipress::data {

class DatasetReader;

/// AST outputs of windows in flat order (ast::infer_windows; the rows of a feature cache).
struct WindowOutputs {
  int64_t n = 0, dim = 0, classes = 0;
  std::vector<float> embedding;  // (n, dim)
  std::vector<float> patch_max;  // (n, dim), nn::ast_pooled(.., PatchMax)
  std::vector<float> logits;     // (n, classes)
};

/// The feature cache format write_feature_cache writes (see the layout above).
constexpr int64_t kFeatureCacheFormat = 2;

/// "fnv1a64:<16 hex digits>" of the file's bytes.
std::string file_content_hash(const std::string& path);

/// True when out is a feature cache of the current format made from the checkpoint whose content
/// hash is ast_hash over exactly reader's episodes (never throws: anything unreadable is false).
bool feature_cache_valid(const std::string& out, const std::string& ast_hash, const DatasetReader& reader);

/// Writes out (atomically: <out>.tmp, then rename) as the cache of (data, ast) from outputs computed
/// elsewhere (finetune-ast's final evaluation): one row per step of every episode of data, in its
/// episode order. task and threshold as the checkpoint's ("click" gets predicted_state).
void write_feature_cache(const std::string& out, const DatasetReader& data, const std::string& ast, const std::string& task,
                         double threshold, const data::WindowOutputs& rows);

/// Reader of a feature cache file.
class FeatureCache {
 public:
  explicit FeatureCache(const std::string& path);
  const std::string& ast_hash() const { return ast_hash_; }
  const std::string& ast_task() const { return ast_task_; }
  int64_t embedding_dim() const { return dim_; }
  int64_t num_classes() const { return classes_; }
  const std::vector<std::string>& episodes() const { return episodes_; }
  /// True if the cache was made from this checkpoint's current content.
  bool matches(const std::string& ast_path) const;
  /// (T, D), (T, C), (T,) row-major arrays of one episode.
  std::vector<float> embedding(const std::string& episode, nn::AstPooling pooling = nn::AstPooling::Cls) const;
  std::vector<float> logits(const std::string& episode) const;
  std::vector<uint8_t> predicted_state(const std::string& episode) const;
  int64_t num_steps(const std::string& episode) const;

 private:
  std::string path_, ast_hash_, ast_task_;
  int64_t dim_ = 0, classes_ = 0, format_ = 1;
  std::vector<std::string> episodes_;
};

}  // namespace ipress::data
