// Reference attention: the full Lq x Lk score matrix per slice, double accumulation, one thread.
#include <cmath>
#include <vector>

#include "check.h"
#include "ipress/kernels/attention.h"
#include "ipress/kernels/naive.h"

namespace ipress::kernels {
namespace {
void check_sdpa(const char* op, int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv) {
  detail::require(BH > 0 && Lq > 0 && Lk > 0 && D > 0 && Dv > 0,
                  std::string(op) + ": bad shape BH=" + std::to_string(BH) + " Lq=" +
                      std::to_string(Lq) + " Lk=" + std::to_string(Lk) + " D=" +
                      std::to_string(D) + " Dv=" + std::to_string(Dv));
}

// P (Lq,Lk) = softmax(scale q k^T) for one slice; also each row's log-sum-exp.
void probabilities(int64_t Lq, int64_t Lk, int64_t D, double scale, const float* q,
                   const float* k, std::vector<double>& P, std::vector<double>& lse) {
  for (int64_t i = 0; i < Lq; ++i) {
    double m = -INFINITY;
    for (int64_t j = 0; j < Lk; ++j) {
      double s = 0.0;
      for (int64_t d = 0; d < D; ++d) s += static_cast<double>(q[i * D + d]) * k[j * D + d];
      P[i * Lk + j] = s * scale;
      m = std::fmax(m, P[i * Lk + j]);
    }
    double sum = 0.0;
    for (int64_t j = 0; j < Lk; ++j) sum += std::exp(P[i * Lk + j] - m);
    lse[i] = m + std::log(sum);
    for (int64_t j = 0; j < Lk; ++j) P[i * Lk + j] = std::exp(P[i * Lk + j] - lse[i]);
  }
}
}  // namespace

void sdpa_forward_naive(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                        const float* q, const float* k, const float* v, float* out, float* lse) {
  check_sdpa("sdpa_forward_naive", BH, Lq, Lk, D, Dv);
  std::vector<double> P(Lq * Lk), l(Lq);
  for (int64_t b = 0; b < BH; ++b) {
    const float* vb = v + b * Lk * Dv;
    probabilities(Lq, Lk, D, scale, q + b * Lq * D, k + b * Lk * D, P, l);
    for (int64_t i = 0; i < Lq; ++i) {
      for (int64_t e = 0; e < Dv; ++e) {
        double acc = 0.0;
        for (int64_t j = 0; j < Lk; ++j) acc += P[i * Lk + j] * vb[j * Dv + e];
        out[(b * Lq + i) * Dv + e] = static_cast<float>(acc);
      }
      if (lse) lse[b * Lq + i] = static_cast<float>(l[i]);
    }
  }
}

void sdpa_backward_naive(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                         const float* q, const float* k, const float* v, const float* out,
                         const float* lse, const float* dout, float* dq, float* dk, float* dv) {
  check_sdpa("sdpa_backward_naive", BH, Lq, Lk, D, Dv);
  // Recomputes P from q, k (out and lse are not needed by this reference).
  (void)out;
  (void)lse;
  std::vector<double> P(Lq * Lk), l(Lq), dS(Lq * Lk);
  for (int64_t b = 0; b < BH; ++b) {
    const float* qb = q + b * Lq * D;
    const float* kb = k + b * Lk * D;
    const float* vb = v + b * Lk * Dv;
    const float* gb = dout + b * Lq * Dv;
    probabilities(Lq, Lk, D, scale, qb, kb, P, l);
    if (dv)
      for (int64_t j = 0; j < Lk; ++j)
        for (int64_t e = 0; e < Dv; ++e) {
          double acc = 0.0;
          for (int64_t i = 0; i < Lq; ++i) acc += P[i * Lk + j] * gb[i * Dv + e];
          dv[(b * Lk + j) * Dv + e] = static_cast<float>(acc);
        }
    for (int64_t i = 0; i < Lq; ++i) {
      // dP_ij = dout_i . v_j; dS_ij = P_ij (dP_ij - sum_j' P_ij' dP_ij')
      double rowdot = 0.0;
      for (int64_t j = 0; j < Lk; ++j) {
        double dp = 0.0;
        for (int64_t e = 0; e < Dv; ++e) dp += static_cast<double>(gb[i * Dv + e]) * vb[j * Dv + e];
        dS[i * Lk + j] = dp;
        rowdot += P[i * Lk + j] * dp;
      }
      for (int64_t j = 0; j < Lk; ++j) dS[i * Lk + j] = P[i * Lk + j] * (dS[i * Lk + j] - rowdot);
    }
    if (dq)
      for (int64_t i = 0; i < Lq; ++i)
        for (int64_t d = 0; d < D; ++d) {
          double acc = 0.0;
          for (int64_t j = 0; j < Lk; ++j) acc += dS[i * Lk + j] * kb[j * D + d];
          dq[(b * Lq + i) * D + d] = static_cast<float>(acc * scale);
        }
    if (dk)
      for (int64_t j = 0; j < Lk; ++j)
        for (int64_t d = 0; d < D; ++d) {
          double acc = 0.0;
          for (int64_t i = 0; i < Lq; ++i) acc += dS[i * Lk + j] * qb[i * D + d];
          dk[(b * Lk + j) * D + d] = static_cast<float>(acc * scale);
        }
  }
}

}  // namespace ipress::kernels
