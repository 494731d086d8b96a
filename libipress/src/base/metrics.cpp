#include "ipress/base/metrics.h"

#include <algorithm>
#include <boost/math/distributions/beta.hpp>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <stdexcept>
#include <string>
#include <utility>

#include "ipress/base/error.h"

namespace ipress {
namespace {

void check_finite(const std::vector<double>& values, const char* what) {
  for (size_t i = 0; i < values.size(); ++i)
    if (!std::isfinite(values[i]))
      throw Error(std::string(what) + ": value " + std::to_string(i) + " is not finite");
}

// (value, weight) pairs sorted by value, weights normalised to sum 1.
std::vector<std::pair<double, double>> sorted_weighted(const std::vector<double>& x,
                                                       const std::vector<double>& w, const char* what) {
  if (x.empty()) throw Error(std::string("wasserstein_1d: ") + what + " is empty (W1 is undefined)");
  check_finite(x, (std::string("wasserstein_1d: ") + what).c_str());
  if (!w.empty() && w.size() != x.size())
    throw Error(std::string("wasserstein_1d: ") + what + " has " + std::to_string(x.size()) + " values but " +
                std::to_string(w.size()) + " weights");
  std::vector<std::pair<double, double>> p(x.size());
  double total = 0.0;
  for (size_t i = 0; i < x.size(); ++i) {
    const double wi = w.empty() ? 1.0 : w[i];
    if (!std::isfinite(wi) || wi < 0.0)
      throw Error(std::string("wasserstein_1d: ") + what + " weight " + std::to_string(i) +
                  " is negative or not finite");
    p[i] = {x[i], wi};
    total += wi;
  }
  if (!(total > 0.0)) throw Error(std::string("wasserstein_1d: ") + what + " weights sum to zero");
  for (auto& e : p) e.second /= total;
  std::sort(p.begin(), p.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  return p;
}

}  // namespace

double wasserstein_1d(const std::vector<double>& u, const std::vector<double>& v,
                      const std::vector<double>& u_weights, const std::vector<double>& v_weights) {
  const auto a = sorted_weighted(u, u_weights, "first sample");
  const auto b = sorted_weighted(v, v_weights, "second sample");
  // Walk the merged sorted values x_0 <= x_1 <= ...; on [x_k, x_{k+1}) both CDFs are constant:
  // F(x_k) = total weight of the values <= x_k. Ties give zero-width intervals.
  std::vector<double> all;
  all.reserve(a.size() + b.size());
  for (const auto& e : a) all.push_back(e.first);
  for (const auto& e : b) all.push_back(e.first);
  std::inplace_merge(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(a.size()), all.end());
  size_t i = 0, j = 0;
  double fa = 0.0, fb = 0.0, sum = 0.0;
  for (size_t k = 0; k + 1 < all.size(); ++k) {
    const double x = all[k];
    while (i < a.size() && a[i].first <= x) fa += a[i++].second;
    while (j < b.size() && b[j].first <= x) fb += b[j++].second;
    const double dx = all[k + 1] - x;
    if (dx > 0.0) sum += std::fabs(fa - fb) * dx;
  }
  return sum;
}

double quantile(std::vector<double> values, double q) {
  if (values.empty()) throw Error("quantile: empty sample");
  if (!(q >= 0.0 && q <= 1.0)) throw Error("quantile: level " + std::to_string(q) + " is outside [0, 1]");
  check_finite(values, "quantile");
  std::sort(values.begin(), values.end());
  const double h = static_cast<double>(values.size() - 1) * q;
  const size_t lo = static_cast<size_t>(std::floor(h));
  if (lo + 1 >= values.size()) return values.back();
  const double t = h - static_cast<double>(lo);
  const double a = values[lo], b = values[lo + 1];
  // numpy's _lerp: the form anchored at the nearer end, so Q is exact at t = 0 and t = 1.
  return t < 0.5 ? a + (b - a) * t : b - (b - a) * (1.0 - t);
}

SampleSummary summarize(const std::vector<double>& values) {
  if (values.empty()) throw Error("summarize: empty sample");
  check_finite(values, "summarize");
  SampleSummary s;
  s.n = static_cast<int64_t>(values.size());
  s.min = *std::min_element(values.begin(), values.end());
  s.max = *std::max_element(values.begin(), values.end());
  s.q1 = quantile(values, 0.25);
  s.median = quantile(values, 0.5);
  s.q3 = quantile(values, 0.75);
  s.mean = std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(values.size());
  return s;
}

SuccessRate success_rate(int64_t successes, int64_t trials, double level) {
  if (trials < 1) throw Error("success_rate: no trials (n = " + std::to_string(trials) + ")");
  if (successes < 0 || successes > trials)
    throw Error("success_rate: " + std::to_string(successes) + " successes in " + std::to_string(trials) +
                " trials");
  if (!(level > 0.0 && level < 1.0)) throw Error("success_rate: level " + std::to_string(level) + " not in (0, 1)");
  SuccessRate r;
  r.successes = successes;
  r.trials = trials;
  r.level = level;
  r.rate = static_cast<double>(successes) / static_cast<double>(trials);
  r.posterior_mean = static_cast<double>(successes + 1) / static_cast<double>(trials + 2);
  try {
    const boost::math::beta_distribution<double> posterior(static_cast<double>(successes + 1),
                                                           static_cast<double>(trials - successes + 1));
    r.lower = boost::math::quantile(posterior, 0.5 * (1.0 - level));
    r.upper = boost::math::quantile(posterior, 0.5 * (1.0 + level));
  } catch (const std::exception& e) {
    throw Error("success_rate: Beta quantile failed for " + std::to_string(successes) + "/" +
                std::to_string(trials) + ": " + e.what());
  }
  return r;
}

std::string format_success_rate(const SuccessRate& r) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.0f%% [%.0f,%.0f]", 100.0 * r.rate, 100.0 * r.lower, 100.0 * r.upper);
  return buf;
}

double roc_auc(const std::vector<float>& score, const std::vector<uint8_t>& labels) {
  if (score.size() != labels.size()) throw Error("roc_auc: " + std::to_string(score.size()) + " scores for " + std::to_string(labels.size()) + " labels");
  std::vector<size_t> idx(score.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return score[a] < score[b]; });
  double rank_sum_pos = 0;
  int64_t npos = 0;
  for (size_t i = 0; i < idx.size();) {
    size_t j = i;
    while (j < idx.size() && score[idx[j]] == score[idx[i]]) ++j;
    const double avg_rank = 0.5 * (static_cast<double>(i + 1) + static_cast<double>(j));  // 1-based
    for (size_t k = i; k < j; ++k)
      if (labels[idx[k]]) { rank_sum_pos += avg_rank; ++npos; }
    i = j;
  }
  const int64_t nneg = static_cast<int64_t>(labels.size()) - npos;
  if (npos == 0 || nneg == 0) return 0.5;
  return (rank_sum_pos - 0.5 * static_cast<double>(npos) * (npos + 1)) / (static_cast<double>(npos) * nneg);
}

BinaryMetrics binary_metrics(const std::vector<float>& prob, const std::vector<uint8_t>& labels, double threshold) {
  if (prob.size() != labels.size()) throw Error("binary_metrics: " + std::to_string(prob.size()) + " predictions for " + std::to_string(labels.size()) + " labels");
  BinaryMetrics m;
  m.threshold = threshold;
  m.n = static_cast<int64_t>(prob.size());
  for (size_t i = 0; i < prob.size(); ++i) {
    const bool p = prob[i] >= threshold, y = labels[i] != 0;
    if (p && y) ++m.tp; else if (p) ++m.fp; else if (y) ++m.fn; else ++m.tn;
  }
  auto ratio = [](double a, double b) { return b > 0 ? a / b : 0.0; };
  m.precision = ratio(m.tp, m.tp + m.fp);
  m.recall = ratio(m.tp, m.tp + m.fn);
  m.f1 = ratio(2.0 * m.tp, 2.0 * m.tp + m.fp + m.fn);
  m.accuracy = ratio(m.tp + m.tn, m.n);
  m.fn_rate = ratio(m.fn, m.tp + m.fn);
  m.fp_rate = ratio(m.fp, m.fp + m.tn);
  m.roc_auc = roc_auc(prob, labels);
  return m;
}

double average_precision(const std::vector<float>& scores, const std::vector<bool>& positive) {
  if (scores.size() != positive.size())
    throw Error("average_precision: " + std::to_string(scores.size()) + " scores for " + std::to_string(positive.size()) + " labels");
  std::vector<size_t> idx(scores.size());
  std::iota(idx.begin(), idx.end(), size_t{0});
  std::stable_sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return scores[a] > scores[b]; });
  // tied scores form one threshold: precision counted after the whole tie, as sklearn does
  double hits = 0, sum = 0, total = 0;
  for (bool p : positive) total += p ? 1 : 0;
  if (total == 0) return -1;
  for (size_t j = 0; j < idx.size();) {
    size_t e = j;
    double tie_hits = 0;
    while (e < idx.size() && scores[idx[e]] == scores[idx[j]]) tie_hits += positive[idx[e++]] ? 1 : 0;
    hits += tie_hits;
    sum += tie_hits * hits / static_cast<double>(e);
    j = e;
  }
  return sum / total;
}

}  // namespace ipress
