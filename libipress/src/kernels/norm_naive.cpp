// Reference normalisations: two passes in double, one thread.
#include <cmath>
#include <string>
#include <vector>

#include "check.h"
#include "ipress/kernels/naive.h"
#include "ipress/kernels/norm.h"

namespace ipress::kernels {
namespace {
void check_ncs(const char* op, int64_t N, int64_t C, int64_t S) {
  detail::require(N > 0 && C > 0 && S > 0, std::string(op) + ": bad shape (" +
                                               std::to_string(N) + "," + std::to_string(C) + "," +
                                               std::to_string(S) + ")");
}
}  // namespace

void batch_norm_forward_train_naive(int64_t N, int64_t C, int64_t S, const float* x,
                                    const float* gamma, const float* beta, float eps, float* y,
                                    float* mean, float* rstd) {
  check_ncs("batch_norm_forward_train_naive", N, C, S);
  for (int64_t c = 0; c < C; ++c) {
    double sum = 0.0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t s = 0; s < S; ++s) sum += x[(n * C + c) * S + s];
    const double m = sum / double(N * S);
    double sq = 0.0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t s = 0; s < S; ++s) {
        const double d = x[(n * C + c) * S + s] - m;
        sq += d * d;
      }
    const double r = 1.0 / std::sqrt(sq / double(N * S) + eps);
    const double g = gamma ? gamma[c] : 1.0, b = beta ? beta[c] : 0.0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t s = 0; s < S; ++s) {
        const int64_t i = (n * C + c) * S + s;
        y[i] = static_cast<float>((x[i] - m) * r * g + b);
      }
    mean[c] = static_cast<float>(m);
    rstd[c] = static_cast<float>(r);
  }
}

void batch_norm_forward_eval_naive(int64_t N, int64_t C, int64_t S, const float* x,
                                   const float* gamma, const float* beta,
                                   const float* running_mean, const float* running_var, float eps,
                                   float* y) {
  check_ncs("batch_norm_forward_eval_naive", N, C, S);
  for (int64_t c = 0; c < C; ++c) {
    const double r = 1.0 / std::sqrt(double(running_var[c]) + eps);
    const double g = gamma ? gamma[c] : 1.0, b = beta ? beta[c] : 0.0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t s = 0; s < S; ++s) {
        const int64_t i = (n * C + c) * S + s;
        y[i] = static_cast<float>((x[i] - running_mean[c]) * r * g + b);
      }
  }
}

void batch_norm_backward_naive(int64_t N, int64_t C, int64_t S, const float* x,
                               const float* gamma, const float* mean, const float* rstd,
                               const float* dy, float* dx, float* dgamma, float* dbeta) {
  check_ncs("batch_norm_backward_naive", N, C, S);
  const double M = double(N * S);
  for (int64_t c = 0; c < C; ++c) {
    double sum_dy = 0.0, sum_dy_xhat = 0.0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t s = 0; s < S; ++s) {
        const int64_t i = (n * C + c) * S + s;
        sum_dy += dy[i];
        sum_dy_xhat += double(dy[i]) * (x[i] - double(mean[c])) * rstd[c];
      }
    if (dgamma) dgamma[c] = static_cast<float>(sum_dy_xhat);
    if (dbeta) dbeta[c] = static_cast<float>(sum_dy);
    if (!dx) continue;
    const double g = gamma ? gamma[c] : 1.0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t s = 0; s < S; ++s) {
        const int64_t i = (n * C + c) * S + s;
        const double xhat = (x[i] - double(mean[c])) * rstd[c];
        dx[i] = static_cast<float>(g * rstd[c] * (dy[i] - sum_dy / M - xhat * sum_dy_xhat / M));
      }
  }
}

void group_norm_forward_naive(int64_t N, int64_t C, int64_t S, int64_t G, const float* x,
                              const float* gamma, const float* beta, float eps, float* y,
                              float* mean, float* rstd) {
  check_ncs("group_norm_forward_naive", N, C, S);
  detail::require(G > 0 && C % G == 0, "group_norm_forward_naive: groups " + std::to_string(G) +
                                           " must divide channels " + std::to_string(C));
  const int64_t Cg = C / G, M = Cg * S;
  for (int64_t n = 0; n < N; ++n)
    for (int64_t g = 0; g < G; ++g) {
      const float* xg = x + (n * C + g * Cg) * S;
      double sum = 0.0;
      for (int64_t i = 0; i < M; ++i) sum += xg[i];
      const double m = sum / double(M);
      double sq = 0.0;
      for (int64_t i = 0; i < M; ++i) sq += (xg[i] - m) * (xg[i] - m);
      const double r = 1.0 / std::sqrt(sq / double(M) + eps);
      for (int64_t c = 0; c < Cg; ++c) {
        const int64_t ch = g * Cg + c;
        const double ga = gamma ? gamma[ch] : 1.0, be = beta ? beta[ch] : 0.0;
        for (int64_t s = 0; s < S; ++s) {
          const int64_t i = (n * C + ch) * S + s;
          y[i] = static_cast<float>((x[i] - m) * r * ga + be);
        }
      }
      mean[n * G + g] = static_cast<float>(m);
      rstd[n * G + g] = static_cast<float>(r);
    }
}

void group_norm_backward_naive(int64_t N, int64_t C, int64_t S, int64_t G, const float* x,
                               const float* gamma, const float* mean, const float* rstd,
                               const float* dy, float* dx, float* dgamma, float* dbeta) {
  check_ncs("group_norm_backward_naive", N, C, S);
  detail::require(G > 0 && C % G == 0, "group_norm_backward_naive: groups " + std::to_string(G) +
                                           " must divide channels " + std::to_string(C));
  const int64_t Cg = C / G;
  const double M = double(Cg * S);
  std::vector<double> gg(C, 0.0), gb(C, 0.0);
  for (int64_t n = 0; n < N; ++n)
    for (int64_t g = 0; g < G; ++g) {
      const double m = mean[n * G + g], r = rstd[n * G + g];
      double sum_g = 0.0, sum_g_xhat = 0.0;  // of dy*gamma
      for (int64_t c = 0; c < Cg; ++c) {
        const int64_t ch = g * Cg + c;
        const double ga = gamma ? gamma[ch] : 1.0;
        for (int64_t s = 0; s < S; ++s) {
          const int64_t i = (n * C + ch) * S + s;
          const double xhat = (x[i] - m) * r;
          gg[ch] += dy[i] * xhat;
          gb[ch] += dy[i];
          sum_g += dy[i] * ga;
          sum_g_xhat += dy[i] * ga * xhat;
        }
      }
      if (!dx) continue;
      for (int64_t c = 0; c < Cg; ++c) {
        const int64_t ch = g * Cg + c;
        const double ga = gamma ? gamma[ch] : 1.0;
        for (int64_t s = 0; s < S; ++s) {
          const int64_t i = (n * C + ch) * S + s;
          const double xhat = (x[i] - m) * r;
          dx[i] = static_cast<float>(r * (dy[i] * ga - sum_g / M - xhat * sum_g_xhat / M));
        }
      }
    }
  for (int64_t c = 0; c < C; ++c) {
    if (dgamma) dgamma[c] = static_cast<float>(gg[c]);
    if (dbeta) dbeta[c] = static_cast<float>(gb[c]);
  }
}

void layer_norm_forward_naive(int64_t R, int64_t D, const float* x, const float* gamma,
                              const float* beta, float eps, float* y, float* mean, float* rstd) {
  detail::check_rows("layer_norm_forward_naive", R, D);
  for (int64_t r = 0; r < R; ++r) {
    const float* xr = x + r * D;
    double sum = 0.0;
    for (int64_t d = 0; d < D; ++d) sum += xr[d];
    const double m = sum / double(D);
    double sq = 0.0;
    for (int64_t d = 0; d < D; ++d) sq += (xr[d] - m) * (xr[d] - m);
    const double rs = 1.0 / std::sqrt(sq / double(D) + eps);
    for (int64_t d = 0; d < D; ++d)
      y[r * D + d] = static_cast<float>((xr[d] - m) * rs * (gamma ? gamma[d] : 1.0) +
                                        (beta ? beta[d] : 0.0));
    mean[r] = static_cast<float>(m);
    rstd[r] = static_cast<float>(rs);
  }
}

void layer_norm_backward_naive(int64_t R, int64_t D, const float* x, const float* gamma,
                               const float* mean, const float* rstd, const float* dy, float* dx,
                               float* dgamma, float* dbeta) {
  detail::check_rows("layer_norm_backward_naive", R, D);
  std::vector<double> gg(D, 0.0), gb(D, 0.0);
  for (int64_t r = 0; r < R; ++r) {
    const double m = mean[r], rs = rstd[r];
    double sum_g = 0.0, sum_g_xhat = 0.0;
    for (int64_t d = 0; d < D; ++d) {
      const int64_t i = r * D + d;
      const double xhat = (x[i] - m) * rs, ga = gamma ? gamma[d] : 1.0;
      gg[d] += dy[i] * xhat;
      gb[d] += dy[i];
      sum_g += dy[i] * ga;
      sum_g_xhat += dy[i] * ga * xhat;
    }
    if (!dx) continue;
    for (int64_t d = 0; d < D; ++d) {
      const int64_t i = r * D + d;
      const double xhat = (x[i] - m) * rs, ga = gamma ? gamma[d] : 1.0;
      dx[i] = static_cast<float>(rs * (dy[i] * ga - sum_g / D - xhat * sum_g_xhat / D));
    }
  }
  for (int64_t d = 0; d < D; ++d) {
    if (dgamma) dgamma[d] = static_cast<float>(gg[d]);
    if (dbeta) dbeta[d] = static_cast<float>(gb[d]);
  }
}

}  // namespace ipress::kernels
