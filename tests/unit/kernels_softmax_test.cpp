// softmax / log_softmax fast kernels against the naive twins, closed-form properties, aliasing,
// and 1 vs 2 threads (bitwise: each row is computed identically).
#include "ipress/kernels/softmax.h"

#include <cmath>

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
