// ipress features: cached AST embeddings, logits and predicted state per step (ast/features.h,
// data/feature_cache.h; its flags are ast::feature_cache_options()).
#include "commands.h"
#include "ipress/ast/features.h"
#include "option_cli.h"

namespace ipress::apps {

void add_features_command(CLI::App& app) {
  auto o = std::make_shared<ast::FeatureCacheOptions>();
  CLI::App* sub = app.add_subcommand("features", "cache AST embeddings, logits and predicted state per step");
  const auto print = add_table_options(sub, o, ast::feature_cache_options());
  sub->callback([o, print]() {
    if (*print) return print_options(*o, ast::feature_cache_options());
    ast::ensure_feature_cache(*o);
  });
}

}  // namespace ipress::apps
