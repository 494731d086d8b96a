#pragma once
// Helpers shared by the kernels_*_test.cpp files: seeded random buffers, closeness checks that
// report the worst element, and running a kernel at a given thread count.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"
#include "ipress/kernels/naive.h"

namespace ipress::kernels::test {

inline std::vector<float> random_vec(int64_t n, uint64_t seed, double lo = -1.0, double hi = 1.0) {
  Generator g(seed);
  std::vector<float> v(static_cast<std::size_t>(n));
  for (auto& x : v) x = static_cast<float>(g.uniform(lo, hi));
  return v;
}

/// |a - b| <= atol + rtol * |b| elementwise, with atol = atol_rel * max(max|b|, floor) (so the
/// tolerance scales with the magnitude of the reference, as float round-off of long sums does;
/// floor is the magnitude of the terms when the exact result cancels to ~0).
inline ::testing::AssertionResult all_close(const std::vector<float>& a,
                                            const std::vector<float>& b, double rtol,
                                            double atol_rel, double floor = 0.0) {
  if (a.size() != b.size()) return ::testing::AssertionFailure() << "size mismatch";
  double scale = floor;
  for (float v : b) scale = std::max(scale, double(std::fabs(v)));
  const double atol = atol_rel * std::max(scale, 1e-30);
  std::size_t worst = 0;
  double worst_excess = -1.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double d = std::fabs(double(a[i]) - double(b[i]));
    const double excess = d - (atol + rtol * std::fabs(double(b[i])));
    if (std::isnan(a[i]) != std::isnan(b[i])) return ::testing::AssertionFailure() << "NaN at " << i;
    if (excess > worst_excess) {
      worst_excess = excess;
      worst = i;
    }
  }
  if (worst_excess > 0.0)
    return ::testing::AssertionFailure()
           << "element " << worst << ": " << a[worst] << " vs reference " << b[worst]
           << " (rtol " << rtol << ", atol " << atol << ", max|ref| " << scale << ")";
  return ::testing::AssertionSuccess();
}

/// x rounded to bfloat16, to nearest even (bit by bit, independent of the library's rounding).
inline float bf16_round(float x) {
  uint32_t u;
  std::memcpy(&u, &x, 4);
  u += 0x7FFFu + ((u >> 16) & 1u);
  u &= 0xFFFF0000u;
  float y;
  std::memcpy(&y, &u, 4);
  return y;
}

/// Every element rounded with bf16_round.
inline std::vector<float> rounded(std::vector<float> v) {
  for (float& x : v) x = bf16_round(x);
  return v;
}

inline bool bitwise_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

/// Runs f with the library thread count set to n, restoring the previous count.
template <class F>
void with_threads(int n, F&& f) {
  const int prev = num_threads();
  set_num_threads(n);
  f();
  set_num_threads(prev);
}

/// gemm on random operands (op(A) M x K, op(B) K x N, C M x N, row strides padded by pad) against
/// gemm_naive on reference(A), reference(B) (each a std::vector<float>): float32 sums of K
/// products of values in [-1, 1], so 1e-4 relative to the largest entry.
template <class Reference>
void expect_gemm_matches_naive(bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha,
                               float beta, int64_t pad, uint64_t seed, const Reference& reference) {
  const int64_t lda = (ta ? M : K) + pad, ldb = (tb ? K : N) + pad, ldc = N + pad;
  const auto A = random_vec((ta ? K : M) * lda, seed);
  const auto B = random_vec((tb ? N : K) * ldb, seed + 1);
  auto C = random_vec(M * ldc, seed + 2);
  auto C_ref = C;
  gemm(ta, tb, M, N, K, alpha, A.data(), lda, B.data(), ldb, beta, C.data(), ldc);
  const std::vector<float> Ar = reference(A), Br = reference(B);
  gemm_naive(ta, tb, M, N, K, alpha, Ar.data(), lda, Br.data(), ldb, beta, C_ref.data(), ldc);
  EXPECT_TRUE(all_close(C, C_ref, 1e-4, 1e-4))
      << "ta=" << ta << " tb=" << tb << " M=" << M << " N=" << N << " K=" << K
      << " alpha=" << alpha << " beta=" << beta << " pad=" << pad;
}

/// conv2d's forward and backward outputs of run2d.
struct Conv2dResult {
  std::vector<float> y, dx, dw, db;
};

/// conv2d_forward and conv2d_backward (naive: their double-precision twins) on seeded random x,
/// weight, bias (unless !with_bias) and dy; the outputs start as garbage, so a kernel that adds
/// to them instead of writing them fails.
inline Conv2dResult run2d(const Conv2dShape& s, bool naive, bool with_bias, uint64_t seed) {
  const int64_t OH = s.out_h(), OW = s.out_w();
  const auto x = random_vec(s.n * s.c_in * s.h * s.w, seed);
  const auto w = random_vec(s.c_out * s.c_in * s.kh * s.kw, seed + 1);
  const auto b = random_vec(s.c_out, seed + 2);
  const auto dy = random_vec(s.n * s.c_out * OH * OW, seed + 3);
  Conv2dResult r;
  r.y.assign(s.n * s.c_out * OH * OW, -7.0f);
  r.dx.assign(x.size(), -7.0f);  // garbage: backward must overwrite, not accumulate
  r.dw.assign(w.size(), -7.0f);
  r.db.assign(b.size(), -7.0f);
  const float* bp = with_bias ? b.data() : nullptr;
  if (naive) {
    conv2d_forward_naive(s, x.data(), w.data(), bp, r.y.data());
    conv2d_backward_naive(s, x.data(), w.data(), dy.data(), r.dx.data(), r.dw.data(), r.db.data());
  } else {
    conv2d_forward(s, x.data(), w.data(), bp, r.y.data());
    conv2d_backward(s, x.data(), w.data(), dy.data(), r.dx.data(), r.dw.data(), r.db.data());
  }
  return r;
}

}  // namespace ipress::kernels::test
