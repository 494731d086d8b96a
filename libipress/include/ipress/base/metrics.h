#pragma once
// Statistics of the evaluation: the 1-Wasserstein distance between two 1-D empirical samples,
// quantiles (median, quartiles), a success rate with its Bayesian credible interval, and the
// binary-classification metrics of the click detector and the pretraining evaluation.
//
// Bad input throws ipress::Error (never returns NaN): an empty sample, a NaN or infinite value,
// negative / all-zero / wrongly sized weights, a quantile level outside [0,1], successes > trials.
#include <cstdint>
#include <string>
#include <vector>

namespace ipress {

/// W1(u, v) = integral over x of |F_u(x) - F_v(x)|, F the (weighted) empirical CDFs, computed
/// exactly from the sorted union of both samples (the definition scipy.stats.wasserstein_distance
/// uses). Sizes may differ; ties and negative values are fine. Units are those of the samples.
/// Empty weights = every value weighs 1; otherwise one non-negative weight per value (they are
/// normalised, so only their ratios matter) with a positive sum.
double wasserstein_1d(const std::vector<double>& u, const std::vector<double>& v,
                      const std::vector<double>& u_weights = {}, const std::vector<double>& v_weights = {});

/// The q-quantile (0 <= q <= 1) of a non-empty sample by linear interpolation between order
/// statistics, numpy's default ("linear", Hyndman-Fan type 7): with x sorted and h = (n-1) q,
/// Q(q) = x[floor h] + (h - floor h) (x[floor h + 1] - x[floor h]).
double quantile(std::vector<double> values, double q);

/// Order statistics of a sample (quantiles as in quantile()).
struct SampleSummary {
  int64_t n = 0;
  double min = 0, q1 = 0, median = 0, q3 = 0, max = 0, mean = 0;
};
/// Throws ipress::Error for an empty sample.
SampleSummary summarize(const std::vector<double>& values);

/// s successes in n trials with the equal-tailed credible interval of the posterior
/// Beta(s + 1, n - s + 1) (a Beta(1,1) = uniform prior): [ppf((1 - level)/2), ppf((1 + level)/2)].
struct SuccessRate {
  int64_t successes = 0;
  int64_t trials = 0;
  double rate = 0;            // s / n
  double posterior_mean = 0;  // (s + 1) / (n + 2)
  double lower = 0, upper = 0;
  double level = 0.95;
};
/// Requires 0 <= successes <= trials, trials >= 1 and 0 < level < 1 (else ipress::Error).
SuccessRate success_rate(int64_t successes, int64_t trials, double level = 0.95);
/// "52% [37,67]": rate and interval in whole percent, as the report and figure print them.
std::string format_success_rate(const SuccessRate& r);

/// Binary classification metrics at a threshold on probabilities.
struct BinaryMetrics {
  int64_t n = 0, tp = 0, fp = 0, tn = 0, fn = 0;
  double threshold = 0.5;
  double precision = 0, recall = 0, f1 = 0, accuracy = 0;
  double fn_rate = 0;  // fn / (tp + fn): missed presses among pressed windows
  double fp_rate = 0;  // fp / (fp + tn)
  double roc_auc = 0;  // Mann-Whitney, ties count 1/2; 0.5 if one class is absent
};
BinaryMetrics binary_metrics(const std::vector<float>& prob, const std::vector<uint8_t>& labels, double threshold = 0.5);
double roc_auc(const std::vector<float>& score, const std::vector<uint8_t>& labels);

/// Average precision of scores against binary labels (sklearn's average_precision_score: the mean
/// of the precision at each positive's threshold, tied scores one threshold); -1 without positives.
double average_precision(const std::vector<float>& scores, const std::vector<bool>& positive);

}  // namespace ipress
