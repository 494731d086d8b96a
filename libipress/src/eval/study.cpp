#include "ipress/eval/study.h"

#include <cmath>
#include <string>

#include "ipress/base/error.h"

namespace ipress::eval {
namespace {

void check_strategy(const StrategyOutcomes& s, size_t index, bool paired, int64_t* rollouts) {
  const std::string what = "study: strategy " + std::to_string(index);
  if (s.empty()) throw Error(what + " has no seeds");
  for (size_t k = 0; k < s.size(); ++k) {
    const SeedOutcomes& seed = s[k];
    if (seed.success.size() != seed.peak_fz_n.size())
      throw Error(what + ", seed " + std::to_string(k) + ": " + std::to_string(seed.success.size()) +
                  " success flags but " + std::to_string(seed.peak_fz_n.size()) + " peak forces");
    if (seed.success.empty()) throw Error(what + ", seed " + std::to_string(k) + ": no rollouts");
    for (size_t i = 0; i < seed.success.size(); ++i)
      if (seed.success[i] && !std::isfinite(seed.peak_fz_n[i]))
        throw Error(what + ", seed " + std::to_string(k) + ", rollout " + std::to_string(i) +
                    ": the peak force of a successful rollout is not finite");
    if (paired) {
      if (*rollouts < 0) *rollouts = static_cast<int64_t>(seed.success.size());
      if (static_cast<int64_t>(seed.success.size()) != *rollouts)
        throw Error(what + ", seed " + std::to_string(k) + ": " + std::to_string(seed.success.size()) +
                    " rollouts, but a paired design needs the same start poses (" + std::to_string(*rollouts) +
                    ") in every evaluation");
    }
  }
}

int64_t checked_draw(IndexSource& source, int64_t k) {
  const int64_t i = source.draw(k);
  if (i < 0 || i >= k)
    throw Error("study: the index source drew " + std::to_string(i) + " for a range of " + std::to_string(k));
  return i;
}

}  // namespace

std::vector<double> pooled_successful_forces(const StrategyOutcomes& s) {
  std::vector<double> out;
  for (const SeedOutcomes& seed : s)
    for (size_t i = 0; i < seed.success.size() && i < seed.peak_fz_n.size(); ++i)
      if (seed.success[i]) out.push_back(seed.peak_fz_n[i]);
  return out;
}

SeedSpread seed_spread(const std::vector<double>& values) {
  SeedSpread s;
  s.n = static_cast<int64_t>(values.size());
  if (values.empty()) return s;
  double sum = 0;
  for (double v : values) sum += v;
  s.mean = sum / static_cast<double>(values.size());
  if (values.size() > 1) {
    double ss = 0;
    for (double v : values) ss += (v - s.mean) * (v - s.mean);
    s.sd = std::sqrt(ss / static_cast<double>(values.size() - 1));
  }
  return s;
}

int64_t GeneratorIndexSource::draw(int64_t k) {
  if (k < 1) throw Error("study: cannot draw from an empty range");
  return static_cast<int64_t>(gen_.uniform_int(static_cast<uint64_t>(k)));
}

double StudyBootstrap::prob_lower(size_t a, size_t b) const {
  if (a >= w1.size() || b >= w1.size()) throw Error("study: strategy index out of range");
  if (a == b || replicates == 0) return 0.5;
  double wins = 0;
  for (int64_t r = 0; r < replicates; ++r) {
    const auto& x = w1[a][static_cast<size_t>(r)];
    const auto& y = w1[b][static_cast<size_t>(r)];
    if (x && y) wins += *x < *y ? 1.0 : *x == *y ? 0.5 : 0.0;
    else if (x) wins += 1.0;        // only b undefined: a is lower
    else if (!y) wins += 0.5;       // both undefined: a tie
  }
  return wins / static_cast<double>(replicates);
}

StudyBootstrap bootstrap_study(const std::vector<StrategyOutcomes>& strategies, const std::vector<double>& expert,
                               const BootstrapOptions& o, IndexSource& source) {
  if (expert.empty()) throw Error("study: the expert's force sample is empty");
  for (double v : expert)
    if (!std::isfinite(v)) throw Error("study: the expert's force sample has a non-finite value");
  if (o.replicates < 1) throw Error("study: need at least one bootstrap replicate, got " + std::to_string(o.replicates));
  if (!(o.level > 0 && o.level < 1)) throw Error("study: the interval level must lie in (0, 1)");
  int64_t rollouts = -1;
  for (size_t k = 0; k < strategies.size(); ++k) check_strategy(strategies[k], k, o.paired, &rollouts);

  StudyBootstrap out;
  out.replicates = o.replicates;
  out.paired = o.paired;
  out.level = o.level;
  out.w1.assign(strategies.size(), std::vector<std::optional<double>>(static_cast<size_t>(o.replicates)));
  const int64_t m = static_cast<int64_t>(expert.size());
  std::vector<double> ex(expert.size());
  std::vector<std::vector<int64_t>> seed_draws(strategies.size());
  std::vector<int64_t> poses;
  std::vector<double> pooled;
  for (int64_t r = 0; r < o.replicates; ++r) {
    for (int64_t j = 0; j < m; ++j) ex[static_cast<size_t>(j)] = expert[static_cast<size_t>(checked_draw(source, m))];
    for (size_t k = 0; k < strategies.size(); ++k) {
      const int64_t S = static_cast<int64_t>(strategies[k].size());
      seed_draws[k].resize(static_cast<size_t>(S));
      for (auto& s : seed_draws[k]) s = checked_draw(source, S);
    }
    if (o.paired && !strategies.empty()) {
      poses.resize(static_cast<size_t>(rollouts));
      for (auto& p : poses) p = checked_draw(source, rollouts);
    }
    for (size_t k = 0; k < strategies.size(); ++k) {
      pooled.clear();
      for (int64_t slot : seed_draws[k]) {
        const SeedOutcomes& seed = strategies[k][static_cast<size_t>(slot)];
        const int64_t n = static_cast<int64_t>(seed.success.size());
        for (int64_t i = 0; i < n; ++i) {
          const int64_t p = o.paired ? poses[static_cast<size_t>(i)] : checked_draw(source, n);
          if (seed.success[static_cast<size_t>(p)]) pooled.push_back(seed.peak_fz_n[static_cast<size_t>(p)]);
        }
      }
      if (!pooled.empty()) out.w1[k][static_cast<size_t>(r)] = wasserstein_1d(pooled, ex);
    }
  }
  for (size_t k = 0; k < strategies.size(); ++k) {
    std::vector<double> defined;
    for (const auto& w : out.w1[k])
      if (w) defined.push_back(*w);
    out.undefined.push_back(o.replicates - static_cast<int64_t>(defined.size()));
    if (defined.empty()) {
      out.interval.emplace_back(std::nullopt);
    } else {
      out.interval.emplace_back(std::make_pair(quantile(defined, (1 - o.level) / 2), quantile(defined, (1 + o.level) / 2)));
    }
  }
  return out;
}

}  // namespace ipress::eval
