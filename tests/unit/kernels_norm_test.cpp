// Batch/group/layer norm fast kernels against the naive twins (affine and not, odd shapes,
// batch 1 and 3, skipped gradients); bitwise equality of 1 and 2 threads; a closed-form check
// that normalised output has zero mean and unit variance.
#include "ipress/kernels/naive.h"
#include "ipress/kernels/norm.h"

#include "ipress/base/error.h"
#include "unit/kernels_test_util.h"

namespace ipress::kernels {
namespace {
using test::all_close;
using test::random_vec;

// One-pass double statistics vs two-pass double: both far below float resolution; the outputs
// are float32, so rtol 1e-4 and atol 1e-4 * max(max|ref|, 1) cover the final rounding (inputs,
// gamma and dy are O(1); with 2 samples per statistic dx cancels to ~0, hence the floor 1).
constexpr double kRtol = 1e-4, kAtolRel = 1e-4, kFloor = 1.0;

struct Out {
  std::vector<float> y, mean, rstd, dx, dg, db;
};

enum class Kind { kBatch, kGroup, kLayer };

Out run(Kind kind, int64_t N, int64_t C, int64_t S, int64_t G, bool affine, bool naive,
        uint64_t seed, double offset = 0.0) {
  const int64_t total = N * C * S;
  const int64_t R = N * C;  // layer norm: rows (N*C) of length S
  auto x = random_vec(total, seed, -2.0 + offset, 3.0 + offset);
  const int64_t P = kind == Kind::kLayer ? S : C;
  const auto gamma = random_vec(P, seed + 1, 0.5, 1.5), beta = random_vec(P, seed + 2);
  const auto dy = random_vec(total, seed + 3);
  const int64_t stats = kind == Kind::kBatch ? C : kind == Kind::kGroup ? N * G : R;
  Out o;
  o.y.assign(total, 0);
  o.mean.assign(stats, 0);
  o.rstd.assign(stats, 0);
  o.dx.assign(total, -3);
  o.dg.assign(P, -3);
  o.db.assign(P, -3);
  const float* g = affine ? gamma.data() : nullptr;
  const float* b = affine ? beta.data() : nullptr;
  const float eps = 1e-5f;
  if (kind == Kind::kBatch) {
    (naive ? batch_norm_forward_train_naive : batch_norm_forward_train)(
        N, C, S, x.data(), g, b, eps, o.y.data(), o.mean.data(), o.rstd.data());
    (naive ? batch_norm_backward_naive : batch_norm_backward)(
        N, C, S, x.data(), g, o.mean.data(), o.rstd.data(), dy.data(), o.dx.data(), o.dg.data(),
        o.db.data());
  } else if (kind == Kind::kGroup) {
    (naive ? group_norm_forward_naive : group_norm_forward)(
        N, C, S, G, x.data(), g, b, eps, o.y.data(), o.mean.data(), o.rstd.data());
    (naive ? group_norm_backward_naive : group_norm_backward)(
        N, C, S, G, x.data(), g, o.mean.data(), o.rstd.data(), dy.data(), o.dx.data(),
        o.dg.data(), o.db.data());
  } else {
    (naive ? layer_norm_forward_naive : layer_norm_forward)(R, S, x.data(), g, b, eps, o.y.data(),
                                                            o.mean.data(), o.rstd.data());
    (naive ? layer_norm_backward_naive : layer_norm_backward)(
        R, S, x.data(), g, o.mean.data(), o.rstd.data(), dy.data(), o.dx.data(), o.dg.data(),
        o.db.data());
  }
  return o;
}

void expect_close(const Out& a, const Out& b, const std::string& what) {
  EXPECT_TRUE(all_close(a.y, b.y, kRtol, kAtolRel, kFloor)) << what << " y";
  EXPECT_TRUE(all_close(a.mean, b.mean, kRtol, kAtolRel, kFloor)) << what << " mean";
  EXPECT_TRUE(all_close(a.rstd, b.rstd, kRtol, kAtolRel, kFloor)) << what << " rstd";
  EXPECT_TRUE(all_close(a.dx, b.dx, kRtol, kAtolRel, kFloor)) << what << " dx";
  EXPECT_TRUE(all_close(a.dg, b.dg, kRtol, kAtolRel, kFloor)) << what << " dgamma";
  EXPECT_TRUE(all_close(a.db, b.db, kRtol, kAtolRel, kFloor)) << what << " dbeta";
}

TEST(KernelsNorm, MatchesNaive) {
  struct Case {
    int64_t N, C, S, G;
  };
  const Case cases[] = {{1, 3, 7, 1}, {3, 6, 13, 3}, {3, 8, 35, 4}, {2, 12, 1, 6}, {1, 5, 64, 5}};
  uint64_t seed = 10;
  for (Kind kind : {Kind::kBatch, Kind::kGroup, Kind::kLayer})
    for (const Case& c : cases)
      for (bool affine : {true, false}) {
        const std::string what = "kind " + std::to_string(int(kind)) + " case #" +
                                 std::to_string(&c - cases) + " affine " + std::to_string(affine);
        expect_close(run(kind, c.N, c.C, c.S, c.G, affine, false, seed),
                     run(kind, c.N, c.C, c.S, c.G, affine, true, seed), what);
        seed += 5;
      }
}

// A large mean (|mean|/std ~ 40) does not hurt the one-pass double statistics.
TEST(KernelsNorm, OffsetInputs) {
  for (Kind kind : {Kind::kBatch, Kind::kGroup, Kind::kLayer})
    expect_close(run(kind, 3, 8, 50, 2, true, false, 77, 100.0),
                 run(kind, 3, 8, 50, 2, true, true, 77, 100.0), "offset");
}

TEST(KernelsNorm, NormalisedMoments) {
  const int64_t N = 3, C = 4, S = 50;
  const auto x = random_vec(N * C * S, 5, -3.0, 7.0);
  std::vector<float> y(x.size()), m(C), r(C);
  batch_norm_forward_train(N, C, S, x.data(), nullptr, nullptr, 0.0f, y.data(), m.data(), r.data());
  for (int64_t c = 0; c < C; ++c) {
    double s = 0, ss = 0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t i = 0; i < S; ++i) {
        const double v = y[(n * C + c) * S + i];
        s += v;
        ss += v * v;
      }
    EXPECT_NEAR(s / (N * S), 0.0, 1e-5);
    EXPECT_NEAR(ss / (N * S), 1.0, 1e-4);
  }
}

TEST(KernelsNorm, EvalAndSkippedGradients) {
  const int64_t N = 3, C = 5, S = 9;
  const auto x = random_vec(N * C * S, 1), g = random_vec(C, 2), b = random_vec(C, 3);
  const auto rm = random_vec(C, 4), rv = random_vec(C, 5, 0.5, 2.0);
  std::vector<float> y(x.size()), y_ref(x.size());
  batch_norm_forward_eval(N, C, S, x.data(), g.data(), b.data(), rm.data(), rv.data(), 1e-5f, y.data());
  batch_norm_forward_eval_naive(N, C, S, x.data(), g.data(), b.data(), rm.data(), rv.data(), 1e-5f,
                                y_ref.data());
  EXPECT_TRUE(all_close(y, y_ref, kRtol, kAtolRel, kFloor));
  const auto full = run(Kind::kGroup, N, 6, S, 3, true, true, 9);
  // dx only (dgamma, dbeta skipped) equals the full computation's dx
  const auto x2 = random_vec(N * 6 * S, 9, -2.0, 3.0), g2 = random_vec(6, 10, 0.5, 1.5);
  const auto dy2 = random_vec(N * 6 * S, 12);
  std::vector<float> dx(x2.size());
  group_norm_backward(N, 6, S, 3, x2.data(), g2.data(), full.mean.data(), full.rstd.data(),
                      dy2.data(), dx.data(), nullptr, nullptr);
  EXPECT_TRUE(all_close(dx, full.dx, kRtol, kAtolRel, kFloor));
  EXPECT_THROW(group_norm_forward(N, 6, S, 4, x2.data(), nullptr, nullptr, 1e-5f, dx.data(),
                                  y.data(), y.data()),
               Error);
}

// Large enough for 2 threads; the kernels reduce in a thread-independent order: bitwise equal.
TEST(KernelsNorm, OneThreadEqualsTwoThreads) {
  for (Kind kind : {Kind::kBatch, Kind::kGroup, Kind::kLayer}) {
    Out one, two;
    test::with_threads(1, [&] { one = run(kind, 4, 32, 768, 8, true, false, 3); });
    test::with_threads(2, [&] { two = run(kind, 4, 32, 768, 8, true, false, 3); });
    EXPECT_TRUE(test::bitwise_equal(one.y, two.y));
    EXPECT_TRUE(test::bitwise_equal(one.dx, two.dx));
    EXPECT_TRUE(test::bitwise_equal(one.dg, two.dg));
    EXPECT_TRUE(test::bitwise_equal(one.db, two.db));
  }
}

}  // namespace
}  // namespace ipress::kernels
