#pragma once
// Fused scaled dot-product attention (no mask, not causal), per batch*head slice:
//   P = softmax(scale * q k^T) over keys;  out = P v
// q (BH,Lq,D), k (BH,Lk,D), v (BH,Lk,Dv) -> out (BH,Lq,Dv); lse (BH,Lq) is the log-sum-exp of
// each row of scale * q k^T (the cache backward needs; may be nullptr in forward).
// Backward needs out and lse from forward and OVERWRITES dq (BH,Lq,D), dk (BH,Lk,D),
// dv (BH,Lk,Dv); each may be nullptr. The fast version processes key blocks (flash-style, online
// softmax), never holding an Lq x Lk matrix for a whole slice.
// SdpaLayout says where the slices are. By default (heads 1) slice s of q is rows
// q + s * Lq * D, D apart: (BH, Lq, D) packed. With heads H the BH slices are (b, h) pairs, and
// slice b * H + h of q starts at q + b * Lq * ldq + h * D with rows ldq apart (k, v and out
// likewise with ldk, ldv, ldo, Lk and Dv; dq, dk, dv as q, k, v): the (B, L, H * D) layout a
// Linear writes, used in place without permuting heads out. lse stays (BH, Lq).
#include <cstdint>

namespace ipress::kernels {

struct SdpaLayout {
  int64_t heads = 1;
  int64_t ldq = 0, ldk = 0, ldv = 0, ldo = 0;  // 0: D (q, k) or Dv (v, out), the packed rows
};

void sdpa_forward(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                  const float* q, const float* k, const float* v, float* out, float* lse,
                  const SdpaLayout& layout = {});
void sdpa_backward(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                   const float* q, const float* k, const float* v, const float* out,
                   const float* lse, const float* dout, float* dq, float* dk, float* dv,
                   const SdpaLayout& layout = {});


}  // namespace ipress::kernels
