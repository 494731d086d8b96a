// ipress features: cached AST embeddings, logits and predicted state per step (data/feature_cache.h).
#include "commands.h"
#include "ipress/ast/features.h"
#include "ipress/data/feature_cache.h"

namespace ipress::apps {

void add_features_command(CLI::App& app) {
  auto o = std::make_shared<ast::FeatureCacheOptions>();
  CLI::App* sub = app.add_subcommand("features", "cache AST embeddings, logits and predicted state per step");
  sub->add_option("--data", o->data, "episode file (HDF5)")->required();
  sub->add_option("--ast", o->ast, "AST checkpoint")->required();
  sub->add_option("--out", o->out, "feature cache (HDF5)")->required();
  sub->add_option("--batch", o->batch, "windows per forward pass")->capture_default_str();
  sub->add_option("--threads", o->threads, "threads (0: all cores)")->capture_default_str();
  sub->add_flag("--force", o->force, "rebuild even if the cache is up to date");
  sub->callback([o]() { ast::ensure_feature_cache(*o); });
}

}  // namespace ipress::apps
