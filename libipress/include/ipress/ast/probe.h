#pragma once
// A linear probe: how well a frozen encoder's features separate two classes (the generic AST's
// embedding against the click, finetune-ast's "probe" rows), and the click detector's first head
// (LP-FT). Errors (ipress::Error): sizes that do not match dim, no training rows.
#include <cstdint>
#include <vector>

namespace ipress::ast {

/// L2-regularised, class-balanced logistic regression on standardised features (Newton / IRLS).
/// logit(x) = bias + sum_j weight_j (x_j - mean_j) / scale_j; raw_weight/raw_bias give the same
/// logit as an affine map of x itself (what a Linear head is initialised with).
struct LogisticProbe {
  std::vector<double> mean, scale, weight;
  double bias = 0;
  std::vector<float> predict(const std::vector<float>& x) const;  // probabilities, rows of dim floats
  std::vector<float> raw_weight() const;
  float raw_bias() const;
};
LogisticProbe fit_logistic_probe(const std::vector<float>& x_train, const std::vector<uint8_t>& y_train, int64_t dim,
                                 double l2 = 1e-2);
/// fit_logistic_probe on (x_train, y_train), then its probabilities for x_eval.
std::vector<float> logistic_probe(const std::vector<float>& x_train, const std::vector<uint8_t>& y_train,
                                  const std::vector<float>& x_eval, int64_t dim, double l2 = 1e-2);

}  // namespace ipress::ast
