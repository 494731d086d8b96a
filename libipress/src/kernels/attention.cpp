// Fast attention (to be replaced by the blocked version): currently the reference loops.
#include "ipress/kernels/attention.h"

namespace ipress::kernels {
void sdpa_forward(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                  const float* q, const float* k, const float* v, float* out, float* lse) {
  sdpa_forward_naive(BH, Lq, Lk, D, Dv, scale, q, k, v, out, lse);
}
void sdpa_backward(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                   const float* q, const float* k, const float* v, const float* out,
                   const float* lse, const float* dout, float* dq, float* dk, float* dv) {
  sdpa_backward_naive(BH, Lq, Lk, D, Dv, scale, q, k, v, out, lse, dout, dq, dk, dv);
}
}  // namespace ipress::kernels
