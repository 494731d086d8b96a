// softmax / log_softmax fast kernels against the naive twins, closed-form properties, aliasing,
// and 1 vs 2 threads (bitwise: each row is computed identically).
#include "ipress/kernels/naive.h"
#include "ipress/kernels/softmax.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "unit/kernels_test_util.h"

namespace ipress::kernels {
namespace {
using test::all_close;
using test::random_vec;

// Eigen's vectorised exp is within ~2 ulp; rtol 1e-5 plus 1e-6 of the largest value.
constexpr double kRtol = 1e-5, kAtolRel = 1e-6;

TEST(KernelsSoftmax, MatchesNaive) {
  for (auto [R, D] : {std::pair<int64_t, int64_t>{1, 1}, {3, 7}, {5, 350}, {2, 1000}}) {
    const auto x = random_vec(R * D, R + D, -20.0, 20.0), dy = random_vec(R * D, 3);
    std::vector<float> y(R * D), yr(R * D), dx(R * D), dxr(R * D);
    softmax_forward(R, D, x.data(), y.data());
    softmax_forward_naive(R, D, x.data(), yr.data());
    EXPECT_TRUE(all_close(y, yr, kRtol, kAtolRel)) << R << "x" << D;
    softmax_backward(R, D, yr.data(), dy.data(), dx.data());
    softmax_backward_naive(R, D, yr.data(), dy.data(), dxr.data());
    EXPECT_TRUE(all_close(dx, dxr, 1e-4, 1e-5)) << R << "x" << D;
    log_softmax_forward(R, D, x.data(), y.data());
    log_softmax_forward_naive(R, D, x.data(), yr.data());
    EXPECT_TRUE(all_close(y, yr, kRtol, kAtolRel)) << R << "x" << D;
    log_softmax_backward(R, D, yr.data(), dy.data(), dx.data());
    log_softmax_backward_naive(R, D, yr.data(), dy.data(), dxr.data());
    EXPECT_TRUE(all_close(dx, dxr, 1e-4, 1e-5)) << R << "x" << D;
  }
}

TEST(KernelsSoftmax, RowsSumToOneAndInPlace) {
  const int64_t R = 4, D = 33;
  auto x = random_vec(R * D, 9, -50.0, 50.0);
  const auto x0 = x;
  std::vector<float> ref(R * D);
  log_softmax_forward_naive(R, D, x0.data(), ref.data());
  log_softmax_forward(R, D, x.data(), x.data());  // in place
  EXPECT_TRUE(all_close(x, ref, kRtol, kAtolRel));
  softmax_forward(R, D, x0.data(), x.data());
  for (int64_t r = 0; r < R; ++r) {
    double s = 0;
    for (int64_t d = 0; d < D; ++d) s += x[r * D + d];
    EXPECT_NEAR(s, 1.0, 1e-5);
  }
  // large logits do not overflow
  std::vector<float> big = {1000.0f, 1000.0f}, out(2);
  softmax_forward(1, 2, big.data(), out.data());
  EXPECT_FLOAT_EQ(out[0], 0.5f);
}

// The row exp itself (through softmax over two entries [x, 0]: y0 = e^x / (e^x + 1), so
// e^x = y0 / y1 with y1 = 1 - y0 exactly where e^x << 1) against double precision over [-87, 0],
// and the edge cases: -inf entries give exactly 0, a NaN stays NaN, a row of one is 1, and every
// row length's tail (masked lanes) gives the values of the same elements in a long row.
TEST(KernelsSoftmax, RowExpIsAccurateAndTailIndependent) {
  double worst = 0;
  for (int i = 0; i <= 2000; ++i) {
    const float x = -87.0f * float(i) / 2000.0f;
    std::vector<float> in = {x, 0.0f}, out(2);
    softmax_forward(1, 2, in.data(), out.data());
    const double ref = std::exp(double(x)) / (std::exp(double(x)) + 1.0);
    worst = std::max(worst, std::fabs(out[0] - ref) / ref);
  }
  EXPECT_LT(worst, 3e-7) << worst;  // a few ulp of float (2^-24 = 6e-8), sum and division included
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<float> masked = {1.0f, -inf, 2.0f, -inf}, y(4);
  softmax_forward(1, 4, masked.data(), y.data());
  EXPECT_EQ(y[1], 0.0f);
  EXPECT_EQ(y[3], 0.0f);
  EXPECT_NEAR(y[0] + y[2], 1.0f, 1e-6);
  std::vector<float> nan_row = {1.0f, std::nanf(""), 0.5f}, z(3);
  softmax_forward(1, 3, nan_row.data(), z.data());
  EXPECT_TRUE(std::isnan(z[1]));
  std::vector<float> one = {-3.0f}, w(1);
  softmax_forward(1, 1, one.data(), w.data());
  EXPECT_EQ(w[0], 1.0f);
  // exp(x_i - max) of a prefix equals that of the whole row where both share the max (x_0).
  const int64_t D = 37;
  auto x = random_vec(D, 5, -10.0, 0.0);
  x[0] = 1.0f;
  std::vector<float> full(D);
  log_softmax_forward(1, D, x.data(), full.data());
  for (int64_t d = 1; d <= D; ++d) {
    std::vector<float> part(d);
    softmax_forward(1, d, x.data(), part.data());
    // part_i * sum_d = exp(x_i - 1) = the full row's exp(x_i - 1) for every i < d
    double sum = 0;
    for (int64_t i = 0; i < d; ++i) sum += part[i];
    EXPECT_NEAR(part[d - 1] / part[0], std::exp(full[d - 1] - full[0]), 1e-6 * std::exp(full[d - 1] - full[0]) + 1e-12)
        << "row length " << d;
    EXPECT_NEAR(sum, 1.0, 1e-6) << d;
  }
}

TEST(KernelsSoftmax, OneThreadEqualsTwoThreads) {
  const int64_t R = 512, D = 350;
  const auto x = random_vec(R * D, 1, -5.0, 5.0);
  std::vector<float> a(R * D), b(R * D);
  test::with_threads(1, [&] { softmax_forward(R, D, x.data(), a.data()); });
  test::with_threads(2, [&] { softmax_forward(R, D, x.data(), b.data()); });
  EXPECT_TRUE(test::bitwise_equal(a, b));
}

}  // namespace
}  // namespace ipress::kernels
