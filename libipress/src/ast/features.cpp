// Building the AST feature cache (ast/features.h).
#include "ipress/ast/features.h"

#include <cstdio>
#include <optional>

#include "ipress/ast/click_detector.h"
#include "ipress/base/dist.h"
#include "ipress/base/error.h"
#include "ipress/base/output_lock.h"
#include "ipress/base/threads.h"
#include "ipress/data/audio_windows.h"
#include "ipress/data/dataset.h"
#include "ipress/data/feature_cache.h"

namespace ipress::ast {

CacheStatus ensure_feature_cache(const FeatureCacheOptions& o) {
  if (o.data.empty() || o.ast.empty() || o.out.empty()) throw Error("features: --data, --ast and --out are required");
  data::DatasetReader reader(o.data);
  const std::string hash = data::file_content_hash(o.ast);
  // Trainings running at once may share one cache: the first to get here rebuilds a stale one,
  // the others wait and then find it valid. A valid cache in a directory where no lock file can
  // be made (read-only) is still reused.
  // Under MPI rank 0 alone locks, checks and writes the cache; every rank runs its share of the
  // windows (ast::infer_windows).
  std::optional<OutputLock> lock;
  int64_t reuse = 0;
  if (dist::is_root()) {
    try {
      lock.emplace(o.out, "features", /*wait=*/true);
    } catch (const Error&) {
      if (o.force || !data::feature_cache_valid(o.out, hash, reader)) throw;
    }
    reuse = !o.force && data::feature_cache_valid(o.out, hash, reader) ? 1 : 0;
  }
  dist::broadcast(&reuse, sizeof reuse);
  if (reuse) {
    if (!o.quiet) std::fprintf(stderr, "features: %s is up to date for %s (%s), reused\n", o.out.c_str(), o.ast.c_str(), hash.c_str());
    return CacheStatus::Reused;
  }
  const ThreadCountScope thread_scope(o.threads);
  ast::AstCheckpoint ck = ast::load_ast_checkpoint(o.ast);
  data::AudioWindows windows(reader, {}, /*require_labels=*/false);
  const data::WindowOutputs wo = ast::infer_windows(*ck.model, windows, ck.norm, o.batch, o.quiet ? "" : "features");
  double threshold = 0.5;
  auto it = ck.meta.extra.find("click.threshold");
  if (it != ck.meta.extra.end()) threshold = std::stod(it->second);
  if (!dist::is_root()) return CacheStatus::Built;
  data::write_feature_cache(o.out, reader, o.ast, ck.task, threshold, wo);
  if (!o.quiet) std::fprintf(stderr, "features: wrote %s (%lld steps, D=%lld, C=%lld)\n", o.out.c_str(),
                             static_cast<long long>(windows.size()), static_cast<long long>(wo.dim), static_cast<long long>(wo.classes));
  return CacheStatus::Built;
}

}  // namespace ipress::ast
