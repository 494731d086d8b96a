#pragma once
// Normalisation kernels, PyTorch semantics (biased variance in the normalisation, eps inside
// the square root). Statistics are accumulated in double. gamma/beta may be nullptr (no affine
// transform: gamma = 1, beta = 0). Forward writes y and the caches mean/rstd (rstd =
// 1/sqrt(var + eps)); backward takes them and OVERWRITES dx, dgamma, dbeta (each may be
// nullptr). Running-statistics updates are the caller's: var = 1/rstd^2 - eps (biased), and the
// unbiased estimate is var * M/(M-1) with M = N*S.
#include <cstdint>

namespace ipress::kernels {

// x viewed (N,C,S): S = H*W (or L); statistics over (N,S) per channel. gamma, beta (C).
void batch_norm_forward_train(int64_t N, int64_t C, int64_t S, const float* x, const float* gamma,
                              const float* beta, float eps, float* y, float* mean, float* rstd);
void batch_norm_forward_eval(int64_t N, int64_t C, int64_t S, const float* x, const float* gamma,
                             const float* beta, const float* running_mean,
                             const float* running_var, float eps, float* y);
// train-mode backward (mean/rstd from batch_norm_forward_train)
void batch_norm_backward(int64_t N, int64_t C, int64_t S, const float* x, const float* gamma,
                         const float* mean, const float* rstd, const float* dy, float* dx,
                         float* dgamma, float* dbeta);

// x viewed (N,C,S), G groups dividing C; statistics per (n,g) over (C/G)*S. gamma, beta (C);
// mean, rstd (N*G).
void group_norm_forward(int64_t N, int64_t C, int64_t S, int64_t G, const float* x,
                        const float* gamma, const float* beta, float eps, float* y, float* mean,
                        float* rstd);
void group_norm_backward(int64_t N, int64_t C, int64_t S, int64_t G, const float* x,
                         const float* gamma, const float* mean, const float* rstd, const float* dy,
                         float* dx, float* dgamma, float* dbeta);

// x viewed (R,D): normalise each row. gamma, beta (D); mean, rstd (R).
void layer_norm_forward(int64_t R, int64_t D, const float* x, const float* gamma,
                        const float* beta, float eps, float* y, float* mean, float* rstd);
void layer_norm_backward(int64_t R, int64_t D, const float* x, const float* gamma,
                         const float* mean, const float* rstd, const float* dy, float* dx,
                         float* dgamma, float* dbeta);


}  // namespace ipress::kernels
