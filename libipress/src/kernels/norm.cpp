// Fast normalisations (to be replaced): currently the reference loops.
#include "ipress/kernels/norm.h"

namespace ipress::kernels {
void batch_norm_forward_train(int64_t N, int64_t C, int64_t S, const float* x, const float* g,
                              const float* b, float eps, float* y, float* m, float* r) {
  batch_norm_forward_train_naive(N, C, S, x, g, b, eps, y, m, r);
}
void batch_norm_forward_eval(int64_t N, int64_t C, int64_t S, const float* x, const float* g,
                             const float* b, const float* rm, const float* rv, float eps,
                             float* y) {
  batch_norm_forward_eval_naive(N, C, S, x, g, b, rm, rv, eps, y);
}
void batch_norm_backward(int64_t N, int64_t C, int64_t S, const float* x, const float* g,
                         const float* m, const float* r, const float* dy, float* dx, float* dg,
                         float* db) {
  batch_norm_backward_naive(N, C, S, x, g, m, r, dy, dx, dg, db);
}
void group_norm_forward(int64_t N, int64_t C, int64_t S, int64_t G, const float* x,
                        const float* g, const float* b, float eps, float* y, float* m, float* r) {
  group_norm_forward_naive(N, C, S, G, x, g, b, eps, y, m, r);
}
void group_norm_backward(int64_t N, int64_t C, int64_t S, int64_t G, const float* x,
                         const float* g, const float* m, const float* r, const float* dy,
                         float* dx, float* dg, float* db) {
  group_norm_backward_naive(N, C, S, G, x, g, m, r, dy, dx, dg, db);
}
void layer_norm_forward(int64_t R, int64_t D, const float* x, const float* g, const float* b,
                        float eps, float* y, float* m, float* r) {
  layer_norm_forward_naive(R, D, x, g, b, eps, y, m, r);
}
void layer_norm_backward(int64_t R, int64_t D, const float* x, const float* g, const float* m,
                         const float* r, const float* dy, float* dx, float* dg, float* db) {
  layer_norm_backward_naive(R, D, x, g, m, r, dy, dx, dg, db);
}
}  // namespace ipress::kernels
