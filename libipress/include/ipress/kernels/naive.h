#pragma once
// The slow twins of the kernels: plain single-threaded loops (double accumulation where it
// matters), the references every fast kernel is tested and benchmarked against. Internal: built
// into the tensor layer for tests and bench/, not installed.
#include <cstdint>

#include "ipress/kernels/attention.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"
#include "ipress/kernels/norm.h"
#include "ipress/kernels/pool.h"
#include "ipress/kernels/softmax.h"

namespace ipress::kernels {

// ---- gemm.h ----
void gemm_naive(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                int64_t ldc);
void gemm_batched_naive(bool trans_a, bool trans_b, int64_t count, int64_t M, int64_t N,
                        int64_t K, float alpha, const float* A, int64_t lda, int64_t stride_a,
                        const float* B, int64_t ldb, int64_t stride_b, float beta, float* C,
                        int64_t ldc, int64_t stride_c);

// ---- conv.h ----
void conv2d_forward_naive(const Conv2dShape& s, const float* x, const float* weight,
                          const float* bias, float* y);
void conv2d_backward_naive(const Conv2dShape& s, const float* x, const float* weight,
                           const float* dy, float* dx, float* dweight, float* dbias);
void conv1d_forward_naive(const Conv1dShape& s, const float* x, const float* weight,
                          const float* bias, float* y);
void conv1d_backward_naive(const Conv1dShape& s, const float* x, const float* weight,
                           const float* dy, float* dx, float* dweight, float* dbias);
void conv_transpose1d_forward_naive(const ConvTranspose1dShape& s, const float* x,
                                    const float* weight, const float* bias, float* y);
void conv_transpose1d_backward_naive(const ConvTranspose1dShape& s, const float* x,
                                     const float* weight, const float* dy, float* dx,
                                     float* dweight, float* dbias);

// ---- norm.h ----
void batch_norm_forward_train_naive(int64_t N, int64_t C, int64_t S, const float* x,
                                    const float* gamma, const float* beta, float eps, float* y,
                                    float* mean, float* rstd);
void batch_norm_forward_eval_naive(int64_t N, int64_t C, int64_t S, const float* x,
                                   const float* gamma, const float* beta,
                                   const float* running_mean, const float* running_var, float eps,
                                   float* y);
void batch_norm_backward_naive(int64_t N, int64_t C, int64_t S, const float* x,
                               const float* gamma, const float* mean, const float* rstd,
                               const float* dy, float* dx, float* dgamma, float* dbeta);
void group_norm_forward_naive(int64_t N, int64_t C, int64_t S, int64_t G, const float* x,
                              const float* gamma, const float* beta, float eps, float* y,
                              float* mean, float* rstd);
void group_norm_backward_naive(int64_t N, int64_t C, int64_t S, int64_t G, const float* x,
                               const float* gamma, const float* mean, const float* rstd,
                               const float* dy, float* dx, float* dgamma, float* dbeta);
void layer_norm_forward_naive(int64_t R, int64_t D, const float* x, const float* gamma,
                              const float* beta, float eps, float* y, float* mean, float* rstd);
void layer_norm_backward_naive(int64_t R, int64_t D, const float* x, const float* gamma,
                               const float* mean, const float* rstd, const float* dy, float* dx,
                               float* dgamma, float* dbeta);

// ---- pool.h ----
void max_pool2d_forward_naive(const Pool2dShape& s, const float* x, float* y, int64_t* argmax);
void max_pool2d_backward_naive(const Pool2dShape& s, const float* dy, const int64_t* argmax,
                               float* dx);
void avg_pool2d_forward_naive(const Pool2dShape& s, const float* x, float* y);
void avg_pool2d_backward_naive(const Pool2dShape& s, const float* dy, float* dx);

// ---- softmax.h ----
void softmax_forward_naive(int64_t R, int64_t D, const float* x, float* y);
void softmax_backward_naive(int64_t R, int64_t D, const float* y, const float* dy, float* dx);
void log_softmax_forward_naive(int64_t R, int64_t D, const float* x, float* y);
void log_softmax_backward_naive(int64_t R, int64_t D, const float* y, const float* dy, float* dx);

// ---- attention.h ----
void sdpa_forward_naive(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                        const float* q, const float* k, const float* v, float* out, float* lse);
void sdpa_backward_naive(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                         const float* q, const float* k, const float* v, const float* out,
                         const float* lse, const float* dout, float* dq, float* dk, float* dv);

}  // namespace ipress::kernels
