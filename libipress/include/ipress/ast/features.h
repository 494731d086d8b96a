#pragma once
// Building the AST feature cache of an episode file (`ipress features`, and train-policy through
// diffusion/ast_features.h): the AST's outputs for the 3-s window ending at each step, computed once
// because the AST is frozen during policy training. The file format is data/feature_cache.h.
// ensure_feature_cache reuses a valid cache (data::feature_cache_valid) and rebuilds it otherwise
// (atomically: <out>.tmp then rename), under a waiting lock on out so that trainings sharing one
// cache rebuild it only once.
// Errors (ipress::Error): not an AST checkpoint / wrong input size (ast/click_detector.h), a
// dataset without audio, an unwritable output.
#include <string>

#include "ipress/base/option_table.h"

namespace ipress::ast {

struct FeatureCacheOptions {
  std::string data;   // episode file
  std::string ast;    // AST checkpoint
  std::string out;    // feats.h5
  int batch = 16;
  int threads = 0;    // <= 0: all cores
  bool force = false; // rebuild even if valid
  bool quiet = false;
};

enum class CacheStatus { Reused, Built };

/// Makes sure options.out is a valid cache for (data, ast); returns what it did.
CacheStatus ensure_feature_cache(const FeatureCacheOptions& options);

/// The rows of FeatureCacheOptions (base/option_table.h): `ipress features`'s flags. A cache
/// depends only on its data and AST: no row is a Setting.
const OptionTable<FeatureCacheOptions>& feature_cache_options();

}  // namespace ipress::ast
