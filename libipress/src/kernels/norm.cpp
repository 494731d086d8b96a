// Fast normalisations: one pass over the data for the statistics (sum and sum of squares in
// double, vectorised with omp simd; var = E[x^2] - mean^2 is safe in double for float inputs
// unless |mean|/std exceeds ~1e6), one pass for the output. Parallel over channels (batch
// norm), (sample, group) pairs (group norm) or rows (layer norm). Parameter gradients are
// reduced over fixed-size blocks in a fixed order, so every result here is bitwise the same
// for any thread count.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "check.h"
#include "ipress/kernels/norm.h"
#include "parallel.h"
#include "parallel_sum.h"

namespace ipress::kernels {
namespace {

void check_ncs(const char* op, int64_t N, int64_t C, int64_t S) {
  detail::require(N > 0 && C > 0 && S > 0, std::string(op) + ": bad shape (" +
                                               std::to_string(N) + "," + std::to_string(C) + "," +
                                               std::to_string(S) + ")");
}
void check_groups(const char* op, int64_t C, int64_t G) {
  detail::require(G > 0 && C % G == 0, std::string(op) + ": groups " + std::to_string(G) +
                                           " must divide channels " + std::to_string(C));
}

int threads(double elements) {
  return detail::threads_for(elements, 1.0e5);
}

// sum and sum of squares of x[0..n) in double.
inline void sums(const float* x, int64_t n, double& s, double& ss) {
  double a = 0.0, b = 0.0;
#pragma omp simd reduction(+ : a, b)
  for (int64_t i = 0; i < n; ++i) {
    const double v = x[i];
    a += v;
    b += v * v;
  }
  s += a;
  ss += b;
}

// sum of dy and of dy*x over [0..n) in double.
inline void grad_sums(const float* dy, const float* x, int64_t n, double& s, double& sx) {
  double a = 0.0, b = 0.0;
#pragma omp simd reduction(+ : a, b)
  for (int64_t i = 0; i < n; ++i) {
    a += dy[i];
    b += double(dy[i]) * x[i];
  }
  s += a;
  sx += b;
}

inline void affine(const float* x, int64_t n, float a, float b, float* y) {
#pragma omp simd
  for (int64_t i = 0; i < n; ++i) y[i] = x[i] * a + b;
}

inline double rstd_of(double s, double ss, double count, double eps, double& mean) {
  mean = s / count;
  const double var = std::max(0.0, ss / count - mean * mean);
  return 1.0 / std::sqrt(var + eps);
}

}  // namespace

void batch_norm_forward_train(int64_t N, int64_t C, int64_t S, const float* x, const float* gamma,
                              const float* beta, float eps, float* y, float* mean, float* rstd) {
  check_ncs("batch_norm_forward_train", N, C, S);
  detail::parallel_for(threads(double(N) * C * S), C, [&](int64_t c) {
    double s = 0.0, ss = 0.0, m;
    for (int64_t n = 0; n < N; ++n) sums(x + (n * C + c) * S, S, s, ss);
    const double r = rstd_of(s, ss, double(N * S), eps, m);
    const float a = static_cast<float>(r * (gamma ? gamma[c] : 1.0f));
    const float b = static_cast<float>((beta ? beta[c] : 0.0f) - m * a);
    for (int64_t n = 0; n < N; ++n) affine(x + (n * C + c) * S, S, a, b, y + (n * C + c) * S);
    mean[c] = static_cast<float>(m);
    rstd[c] = static_cast<float>(r);
  });
}

void batch_norm_forward_eval(int64_t N, int64_t C, int64_t S, const float* x, const float* gamma,
                             const float* beta, const float* running_mean,
                             const float* running_var, float eps, float* y) {
  check_ncs("batch_norm_forward_eval", N, C, S);
  detail::parallel_for(threads(double(N) * C * S), N * C, [&](int64_t nc) {
    const int64_t c = nc % C;
    const double r = 1.0 / std::sqrt(double(running_var[c]) + eps);
    const float a = static_cast<float>(r * (gamma ? gamma[c] : 1.0f));
    const float b = static_cast<float>((beta ? beta[c] : 0.0f) - running_mean[c] * double(a));
    affine(x + nc * S, S, a, b, y + nc * S);
  });
}

void batch_norm_backward(int64_t N, int64_t C, int64_t S, const float* x, const float* gamma,
                         const float* mean, const float* rstd, const float* dy, float* dx,
                         float* dgamma, float* dbeta) {
  check_ncs("batch_norm_backward", N, C, S);
  const double M = double(N * S);
  detail::parallel_for(threads(2.0 * N * C * S), C, [&](int64_t c) {
    double s = 0.0, sx = 0.0;
    for (int64_t n = 0; n < N; ++n) grad_sums(dy + (n * C + c) * S, x + (n * C + c) * S, S, s, sx);
    const double m = mean[c], r = rstd[c];
    const double s_xhat = r * (sx - m * s);  // sum dy * xhat
    if (dgamma) dgamma[c] = static_cast<float>(s_xhat);
    if (dbeta) dbeta[c] = static_cast<float>(s);
    if (!dx) return;
    // dx = g r (dy - s/M - xhat s_xhat/M) = A dy + B x + K
    const double g = gamma ? gamma[c] : 1.0;
    const float A = static_cast<float>(g * r);
    const float B = static_cast<float>(-g * r * r * s_xhat / M);
    const float K = static_cast<float>(-g * r * s / M + g * r * r * m * s_xhat / M);
    for (int64_t n = 0; n < N; ++n) {
      const float* d = dy + (n * C + c) * S;
      const float* xv = x + (n * C + c) * S;
      float* o = dx + (n * C + c) * S;
#pragma omp simd
      for (int64_t i = 0; i < S; ++i) o[i] = A * d[i] + B * xv[i] + K;
    }
  });
}

void group_norm_forward(int64_t N, int64_t C, int64_t S, int64_t G, const float* x,
                        const float* gamma, const float* beta, float eps, float* y, float* mean,
                        float* rstd) {
  check_ncs("group_norm_forward", N, C, S);
  check_groups("group_norm_forward", C, G);
  const int64_t Cg = C / G;
  detail::parallel_for(threads(double(N) * C * S), N * G, [&](int64_t ng) {
    const int64_t n = ng / G, g = ng % G;
    const float* xg = x + (n * C + g * Cg) * S;
    double s = 0.0, ss = 0.0, m;
    sums(xg, Cg * S, s, ss);
    const double r = rstd_of(s, ss, double(Cg * S), eps, m);
    for (int64_t c = 0; c < Cg; ++c) {
      const int64_t ch = g * Cg + c;
      const float a = static_cast<float>(r * (gamma ? gamma[ch] : 1.0f));
      const float b = static_cast<float>((beta ? beta[ch] : 0.0f) - m * a);
      affine(xg + c * S, S, a, b, y + (n * C + ch) * S);
    }
    mean[ng] = static_cast<float>(m);
    rstd[ng] = static_cast<float>(r);
  });
}

void group_norm_backward(int64_t N, int64_t C, int64_t S, int64_t G, const float* x,
                         const float* gamma, const float* mean, const float* rstd, const float* dy,
                         float* dx, float* dgamma, float* dbeta) {
  check_ncs("group_norm_backward", N, C, S);
  check_groups("group_norm_backward", C, G);
  const int64_t Cg = C / G;
  const double M = double(Cg * S);
  // Per (n, channel) sums of dy and dy*xhat, reduced over n afterwards in order.
  std::vector<double> s_dy(N * C), s_dy_xhat(N * C);
  detail::parallel_for(threads(2.0 * N * C * S), N * G, [&](int64_t ng) {
    const int64_t n = ng / G, g = ng % G;
    const double m = mean[ng], r = rstd[ng];
    double sum_g = 0.0, sum_g_xhat = 0.0;  // of dy*gamma and dy*gamma*xhat over the group
    for (int64_t c = 0; c < Cg; ++c) {
      const int64_t ch = g * Cg + c, off = (n * C + ch) * S;
      double s = 0.0, sx = 0.0;
      grad_sums(dy + off, x + off, S, s, sx);
      const double sxh = r * (sx - m * s);
      s_dy[n * C + ch] = s;
      s_dy_xhat[n * C + ch] = sxh;
      const double ga = gamma ? gamma[ch] : 1.0;
      sum_g += ga * s;
      sum_g_xhat += ga * sxh;
    }
    if (!dx) return;
    // dx = r (dy ga - sum_g/M - xhat sum_g_xhat/M) = A_c dy + B x + K
    const float B = static_cast<float>(-r * r * sum_g_xhat / M);
    const float K = static_cast<float>(-r * sum_g / M + r * r * m * sum_g_xhat / M);
    for (int64_t c = 0; c < Cg; ++c) {
      const int64_t ch = g * Cg + c, off = (n * C + ch) * S;
      const float A = static_cast<float>(r * (gamma ? gamma[ch] : 1.0f));
      const float* d = dy + off;
      const float* xv = x + off;
      float* o = dx + off;
#pragma omp simd
      for (int64_t i = 0; i < S; ++i) o[i] = A * d[i] + B * xv[i] + K;
    }
  });
  for (int64_t c = 0; c < C; ++c) {
    double a = 0.0, b = 0.0;
    for (int64_t n = 0; n < N; ++n) {
      a += s_dy_xhat[n * C + c];
      b += s_dy[n * C + c];
    }
    if (dgamma) dgamma[c] = static_cast<float>(a);
    if (dbeta) dbeta[c] = static_cast<float>(b);
  }
}

void layer_norm_forward(int64_t R, int64_t D, const float* x, const float* gamma,
                        const float* beta, float eps, float* y, float* mean, float* rstd) {
  detail::check_rows("layer_norm_forward", R, D);
  detail::parallel_for(threads(double(R) * D), R, [&](int64_t r) {
    const float* xr = x + r * D;
    float* yr = y + r * D;
    double s = 0.0, ss = 0.0, m;
    sums(xr, D, s, ss);
    const double rs = rstd_of(s, ss, double(D), eps, m);
    const float mf = static_cast<float>(m), rf = static_cast<float>(rs);
    if (gamma && beta) {
#pragma omp simd
      for (int64_t d = 0; d < D; ++d) yr[d] = (xr[d] - mf) * rf * gamma[d] + beta[d];
    } else {
      for (int64_t d = 0; d < D; ++d)
        yr[d] = (xr[d] - mf) * rf * (gamma ? gamma[d] : 1.0f) + (beta ? beta[d] : 0.0f);
    }
    mean[r] = mf;
    rstd[r] = rf;
  });
}

void layer_norm_backward(int64_t R, int64_t D, const float* x, const float* gamma,
                         const float* mean, const float* rstd, const float* dy, float* dx,
                         float* dgamma, float* dbeta) {
  detail::check_rows("layer_norm_backward", R, D);
  // A plain gamma pointer keeps the inner loops free of per-element selects (which gcc turned
  // into masked gathers).
  std::vector<float> ones;
  if (!gamma) ones.assign(static_cast<std::size_t>(D), 1.0f);
  const float* ga = gamma ? gamma : ones.data();
  // dgamma/dbeta: partial sums over fixed blocks of kRows rows, added in block order.
  constexpr int64_t kRows = 32;
  const int64_t blocks = (R + kRows - 1) / kRows;
  const bool params = dgamma || dbeta;
  std::vector<float> pg(params ? blocks * D : 0), pb(params ? blocks * D : 0);
  detail::parallel_for(threads(3.0 * R * D), blocks, [&](int64_t blk) {
    float* gg = params ? pg.data() + blk * D : nullptr;
    float* gb = params ? pb.data() + blk * D : nullptr;
    if (params) {
      std::fill(gg, gg + D, 0.0f);
      std::fill(gb, gb + D, 0.0f);
    }
    for (int64_t r = blk * kRows; r < std::min(R, (blk + 1) * kRows); ++r) {
      const float* xr = x + r * D;
      const float* d = dy + r * D;
      const float m = mean[r], rs = rstd[r];
      double sum_g = 0.0, sum_g_xhat = 0.0;
#pragma omp simd reduction(+ : sum_g, sum_g_xhat)
      for (int64_t k = 0; k < D; ++k) {
        const float xhat = (xr[k] - m) * rs;
        const float g = d[k] * ga[k];
        sum_g += g;
        sum_g_xhat += double(g) * xhat;
      }
      if (params) {
#pragma omp simd
        for (int64_t k = 0; k < D; ++k) {
          gg[k] += d[k] * ((xr[k] - m) * rs);
          gb[k] += d[k];
        }
      }
      if (!dx) continue;
      const float a = static_cast<float>(sum_g / D), b = static_cast<float>(sum_g_xhat / D);
      float* o = dx + r * D;
#pragma omp simd
      for (int64_t k = 0; k < D; ++k) {
        const float xhat = (xr[k] - m) * rs;
        o[k] = rs * (d[k] * ga[k] - a - xhat * b);
      }
    }
  });
  if (!params) return;
  for (int64_t k = 0; k < D; ++k) {
    double a = 0.0, b = 0.0;
    for (int64_t blk = 0; blk < blocks; ++blk) {
      a += pg[blk * D + k];
      b += pb[blk * D + k];
    }
    if (dgamma) dgamma[k] = static_cast<float>(a);
    if (dbeta) dbeta[k] = static_cast<float>(b);
  }
}

}  // namespace ipress::kernels
