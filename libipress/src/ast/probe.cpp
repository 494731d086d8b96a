// The logistic probe (ast/probe.h): Newton / IRLS on standardised features with Eigen.
#include "ipress/ast/probe.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <string>

#include "ipress/base/error.h"

namespace ipress::ast {

LogisticProbe fit_logistic_probe(const std::vector<float>& x_train, const std::vector<uint8_t>& y_train, int64_t dim,
                                 double l2) {
  const int64_t n = static_cast<int64_t>(y_train.size());
  if (dim <= 0 || static_cast<int64_t>(x_train.size()) != n * dim)
    throw Error("logistic_probe: feature sizes do not match dim " + std::to_string(dim));
  if (n == 0) throw Error("logistic_probe: no training rows");
  using Mat = Eigen::MatrixXd;
  using Vec = Eigen::VectorXd;
  Mat X(n, dim + 1);
  Vec mu = Vec::Zero(dim), sd = Vec::Zero(dim);
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = 0; j < dim; ++j) mu[j] += x_train[i * dim + j];
  mu /= static_cast<double>(n);
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = 0; j < dim; ++j) { const double d = x_train[i * dim + j] - mu[j]; sd[j] += d * d; }
  for (int64_t j = 0; j < dim; ++j) sd[j] = std::sqrt(sd[j] / std::max<int64_t>(1, n - 1)) + 1e-8;
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t j = 0; j < dim; ++j) X(i, j) = (x_train[i * dim + j] - mu[j]) / sd[j];
    X(i, dim) = 1.0;
  }
  int64_t npos = 0;
  for (uint8_t y : y_train) npos += y != 0;
  const double wpos = npos > 0 ? 0.5 * n / npos : 1.0, wneg = npos < n ? 0.5 * n / (n - npos) : 1.0;
  Vec w = Vec::Zero(dim + 1);
  for (int it = 0; it < 30; ++it) {
    Vec z = X * w;
    Vec g = Vec::Zero(dim + 1);
    Vec s(n);
    for (int64_t i = 0; i < n; ++i) {
      const double p = 1.0 / (1.0 + std::exp(-z[i]));
      const double c = y_train[i] ? wpos : wneg;
      g += c * (p - (y_train[i] ? 1.0 : 0.0)) * X.row(i).transpose();
      s[i] = c * std::max(p * (1 - p), 1e-12);
    }
    g /= static_cast<double>(n);
    Mat H = X.transpose() * s.asDiagonal() * X / static_cast<double>(n);
    for (int64_t j = 0; j < dim; ++j) { H(j, j) += l2; g[j] += l2 * w[j]; }
    H(dim, dim) += 1e-9;
    Vec delta = H.ldlt().solve(g);
    w -= delta;
    if (delta.norm() < 1e-8 * (1 + w.norm())) break;
  }
  LogisticProbe probe;
  probe.mean.assign(mu.data(), mu.data() + dim);
  probe.scale.assign(sd.data(), sd.data() + dim);
  probe.weight.assign(w.data(), w.data() + dim);
  probe.bias = w[dim];
  return probe;
}

std::vector<float> LogisticProbe::predict(const std::vector<float>& x) const {
  const int64_t dim = static_cast<int64_t>(weight.size());
  if (dim == 0 || x.size() % static_cast<size_t>(dim) != 0)
    throw Error("logistic_probe: feature sizes do not match dim " + std::to_string(dim));
  const int64_t m = static_cast<int64_t>(x.size()) / dim;
  std::vector<float> p(static_cast<size_t>(m));
  for (int64_t i = 0; i < m; ++i) {
    double z = bias;
    for (int64_t j = 0; j < dim; ++j) z += weight[j] * (x[i * dim + j] - mean[j]) / scale[j];
    p[static_cast<size_t>(i)] = static_cast<float>(1.0 / (1.0 + std::exp(-z)));
  }
  return p;
}

std::vector<float> LogisticProbe::raw_weight() const {
  std::vector<float> r(weight.size());
  for (size_t j = 0; j < weight.size(); ++j) r[j] = static_cast<float>(weight[j] / scale[j]);
  return r;
}

float LogisticProbe::raw_bias() const {
  double b = bias;
  for (size_t j = 0; j < weight.size(); ++j) b -= weight[j] * mean[j] / scale[j];
  return static_cast<float>(b);
}

std::vector<float> logistic_probe(const std::vector<float>& x_train, const std::vector<uint8_t>& y_train,
                                  const std::vector<float>& x_eval, int64_t dim, double l2) {
  if (dim <= 0 || x_eval.size() % static_cast<size_t>(dim) != 0)
    throw Error("logistic_probe: feature sizes do not match dim " + std::to_string(dim));
  return fit_logistic_probe(x_train, y_train, dim, l2).predict(x_eval);
}

}  // namespace ipress::ast
