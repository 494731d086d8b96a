// Max/avg pooling fast kernels against the naive twins (padding, stride, non-square, batch 1
// and 3), ties and NaNs on the stem's shape, a hand-computed case, NaN propagation, bad shapes,
// and 1 vs 2 threads (bitwise).
#include "ipress/kernels/naive.h"
#include "ipress/kernels/pool.h"

#include <cmath>
#include <limits>

#include "ipress/base/error.h"
#include "unit/kernels_test_util.h"

namespace ipress::kernels {
namespace {
using test::random_vec;

Pool2dShape pshape(int64_t n, int64_t c, int64_t h, int64_t w, int64_t kh, int64_t kw, int64_t sh,
                   int64_t sw, int64_t ph, int64_t pw) {
  Pool2dShape s{n, c, h, w, kh, kw, sh, sw};
  s.pad_h = ph;
  s.pad_w = pw;
  return s;
}

TEST(KernelsPool, MatchesNaive) {
  const Pool2dShape shapes[] = {pshape(1, 2, 9, 11, 3, 3, 2, 2, 1, 1),
                                pshape(3, 3, 8, 7, 2, 3, 2, 1, 0, 1),
                                pshape(3, 1, 54, 72, 3, 3, 2, 2, 1, 1),
                                pshape(2, 4, 5, 5, 5, 5, 1, 1, 2, 2)};
  uint64_t seed = 1;
  for (const auto& s : shapes) {
    const int64_t in = s.n * s.c * s.h * s.w, out = s.n * s.c * s.out_h() * s.out_w();
    const auto x = random_vec(in, seed++), dy = random_vec(out, seed++);
    std::vector<float> y(out), y_ref(out), dx(in, 7), dx_ref(in);
    std::vector<int64_t> am(out), am_ref(out);
    max_pool2d_forward(s, x.data(), y.data(), am.data());
    max_pool2d_forward_naive(s, x.data(), y_ref.data(), am_ref.data());
    EXPECT_TRUE(test::bitwise_equal(y, y_ref));
    EXPECT_EQ(am, am_ref);
    max_pool2d_backward(s, dy.data(), am.data(), dx.data());
    max_pool2d_backward_naive(s, dy.data(), am_ref.data(), dx_ref.data());
    EXPECT_TRUE(test::bitwise_equal(dx, dx_ref));
    avg_pool2d_forward(s, x.data(), y.data());
    avg_pool2d_forward_naive(s, x.data(), y_ref.data());
    EXPECT_TRUE(test::all_close(y, y_ref, 1e-6, 1e-6));
    avg_pool2d_backward(s, dy.data(), dx.data());
    avg_pool2d_backward_naive(s, dy.data(), dx_ref.data());
    EXPECT_TRUE(test::all_close(dx, dx_ref, 1e-6, 1e-6));
  }
}

// Ties and NaNs on the stem's shape (3x3, stride 2, pad 1; interior columns take the 16-wide
// path, edges the scalar one): values from {0, 1, 2} make ties in most windows, so the index of
// the first maximum is checked, and NaNs (the last one in a window wins) are sprinkled in.
TEST(KernelsPool, TiesAndNansMatchNaive) {
  for (const Pool2dShape& s : {pshape(2, 3, 27, 70, 3, 3, 2, 2, 1, 1), pshape(1, 2, 9, 40, 2, 3, 1, 3, 0, 1)}) {
    const int64_t in = s.n * s.c * s.h * s.w, out = s.n * s.c * s.out_h() * s.out_w();
    auto x = random_vec(in, 41);
    for (int64_t i = 0; i < in; ++i) x[i] = std::floor((x[i] + 1.0f) * 1.5f);  // {0, 1, 2} (3 rare)
    for (int64_t i = 5; i < in; i += 97) x[i] = std::numeric_limits<float>::quiet_NaN();
    for (int64_t i = 6; i < in; i += 89) x[i] = -std::numeric_limits<float>::infinity();
    std::vector<float> y(out), y_ref(out);
    std::vector<int64_t> am(out), am_ref(out);
    max_pool2d_forward(s, x.data(), y.data(), am.data());
    max_pool2d_forward_naive(s, x.data(), y_ref.data(), am_ref.data());
    EXPECT_TRUE(test::bitwise_equal(y, y_ref));
    EXPECT_EQ(am, am_ref);
  }
}

TEST(KernelsPool, HandComputed) {
  // 1x1x3x3 input, 2x2 window, stride 1, no padding
  const std::vector<float> x = {1, 5, 2, 4, 3, 9, 0, 8, 6};
  const auto s = pshape(1, 1, 3, 3, 2, 2, 1, 1, 0, 0);
  std::vector<float> y(4), a(4);
  std::vector<int64_t> am(4);
  max_pool2d_forward(s, x.data(), y.data(), am.data());
  EXPECT_EQ(y, (std::vector<float>{5, 9, 8, 9}));
  EXPECT_EQ(am, (std::vector<int64_t>{1, 5, 7, 5}));
  avg_pool2d_forward(s, x.data(), a.data());
  EXPECT_EQ(a, (std::vector<float>{13 / 4.f, 19 / 4.f, 15 / 4.f, 26 / 4.f}));
  // padded avg pool counts the padding (count_include_pad=true): corner window sees 1 of 4
  const auto sp = pshape(1, 1, 3, 3, 2, 2, 2, 2, 1, 1);
  std::vector<float> ap(4);
  avg_pool2d_forward(sp, x.data(), ap.data());
  EXPECT_FLOAT_EQ(ap[0], 1.0f / 4.0f);
}

TEST(KernelsPool, NanPropagatesAndBadShapes) {
  std::vector<float> x = {1, std::numeric_limits<float>::quiet_NaN(), 2, 3};
  std::vector<float> y(1);
  std::vector<int64_t> am(1);
  max_pool2d_forward(pshape(1, 1, 2, 2, 2, 2, 1, 1, 0, 0), x.data(), y.data(), am.data());
  EXPECT_TRUE(std::isnan(y[0]));
  EXPECT_EQ(am[0], 1);
  EXPECT_THROW(max_pool2d_forward(pshape(1, 1, 2, 2, 2, 2, 1, 1, 2, 0), x.data(), y.data(), nullptr),
               Error);  // pad > kernel/2
  EXPECT_THROW(avg_pool2d_forward(pshape(1, 1, 2, 2, 3, 3, 1, 1, 0, 0), x.data(), y.data()),
               Error);  // empty output
}

TEST(KernelsPool, OneThreadEqualsTwoThreads) {
  const auto s = pshape(4, 16, 54, 72, 3, 3, 2, 2, 1, 1);
  const auto x = random_vec(s.n * s.c * s.h * s.w, 3);
  const int64_t out = s.n * s.c * s.out_h() * s.out_w();
  std::vector<float> a(out), b(out);
  std::vector<int64_t> ia(out), ib(out);
  test::with_threads(1, [&] { max_pool2d_forward(s, x.data(), a.data(), ia.data()); });
  test::with_threads(2, [&] { max_pool2d_forward(s, x.data(), b.data(), ib.data()); });
  EXPECT_TRUE(test::bitwise_equal(a, b));
  EXPECT_EQ(ia, ib);
}

}  // namespace
}  // namespace ipress::kernels
