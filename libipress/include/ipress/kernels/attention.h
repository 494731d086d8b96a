#pragma once
// Fused scaled dot-product attention (no mask, not causal), per batch*head slice:
//   P = softmax(scale * q k^T) over keys;  out = P v
// q (BH,Lq,D), k (BH,Lk,D), v (BH,Lk,Dv) -> out (BH,Lq,Dv); lse (BH,Lq) is the log-sum-exp of
// each row of scale * q k^T (the cache backward needs; may be nullptr in forward).
// Backward needs out and lse from forward and OVERWRITES dq (BH,Lq,D), dk (BH,Lk,D),
// dv (BH,Lk,Dv); each may be nullptr. The fast version processes key blocks (flash-style, online
// softmax), never holding an Lq x Lk matrix for a whole slice.
#include <cstdint>

namespace ipress::kernels {

void sdpa_forward(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                  const float* q, const float* k, const float* v, float* out, float* lse);
void sdpa_backward(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                   const float* q, const float* k, const float* v, const float* out,
                   const float* lse, const float* dout, float* dq, float* dk, float* dv);

void sdpa_forward_naive(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                        const float* q, const float* k, const float* v, float* out, float* lse);
void sdpa_backward_naive(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                         const float* q, const float* k, const float* v, const float* out,
                         const float* lse, const float* dout, float* dq, float* dk, float* dv);

}  // namespace ipress::kernels
