// matmul and linear: values against direct loops, gradients, errors, threads.
#include <gtest/gtest.h>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/core/ops.h"
#include "ipress/kernels/gemm.h"
#include "support/gradcheck.h"

using namespace ipress;
using ipress::testing::gradcheck;
using V = std::vector<Tensor>;

namespace {
Tensor rnd(const Shape& s, uint64_t seed) {
  Generator g(seed);
  return uniform(s, -1.f, 1.f, g);
}
// Reference product of the trailing two dims in double.
double dot_at(const Tensor& a, const Tensor& b, int64_t batch_a, int64_t batch_b, int64_t i,
              int64_t j) {
  const int64_t M = a.dim(-2), K = a.dim(-1), N = b.dim(-1);
  double s = 0;
  for (int64_t k = 0; k < K; ++k)
    s += double(a.data()[batch_a * M * K + i * K + k]) * b.data()[batch_b * K * N + k * N + j];
  return s;
}
}  // namespace

TEST(OpsLinalg, MatmulValues) {
  Tensor a = rnd({5, 7}, 1), b = rnd({7, 3}, 2);
  Tensor c = matmul(a, b);
  ASSERT_EQ(c.shape(), (Shape{5, 3}));
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(c.at({i, j}), dot_at(a, b, 0, 0, i, j), 1e-5);
  Tensor a4 = rnd({2, 3, 5, 7}, 3), b4 = rnd({2, 3, 7, 4}, 4);
  Tensor c4 = matmul(a4, b4);
  ASSERT_EQ(c4.shape(), (Shape{2, 3, 5, 4}));
  EXPECT_NEAR(c4.at({1, 2, 4, 3}), dot_at(a4, b4, 5, 5, 4, 3), 1e-5);
  Tensor c3 = matmul(rnd({2, 5, 7}, 5), b);  // batched @ shared 2-D
  EXPECT_EQ(c3.shape(), (Shape{2, 5, 3}));
  EXPECT_NEAR(c3.at({1, 4, 2}), dot_at(rnd({2, 5, 7}, 5), b, 1, 0, 4, 2), 1e-5);
}

// Tolerances: products of K <= 7 terms of size 1; default atol 1e-3 / rtol 1e-2.
TEST(OpsLinalg, MatmulGradients) {
  EXPECT_TRUE(gradcheck([](const V& v) { return matmul(v[0], v[1]); }, {rnd({5, 7}, 6), rnd({7, 3}, 7)}));
  EXPECT_TRUE(gradcheck([](const V& v) { return matmul(v[0], v[1]); },
                        {rnd({2, 5, 7}, 8), rnd({2, 7, 3}, 9)}));
  EXPECT_TRUE(gradcheck([](const V& v) { return matmul(v[0], v[1]); },
                        {rnd({2, 3, 5, 7}, 10), rnd({2, 3, 7, 3}, 11)}));
  EXPECT_TRUE(gradcheck([](const V& v) { return matmul(v[0], v[1]); },
                        {rnd({2, 5, 7}, 12), rnd({7, 3}, 13)}));
}

TEST(OpsLinalg, LinearValuesAndGradients) {
  Tensor x = rnd({2, 3, 5}, 14), w = rnd({4, 5}, 15), b = rnd({4}, 16);
  Tensor y = linear(x, w, b);
  ASSERT_EQ(y.shape(), (Shape{2, 3, 4}));
  double ref = b.at({2});
  for (int k = 0; k < 5; ++k) ref += double(x.at({1, 2, k})) * w.at({2, k});
  EXPECT_NEAR(y.at({1, 2, 2}), ref, 1e-5);
  EXPECT_TRUE(gradcheck([](const V& v) { return linear(v[0], v[1], v[2]); }, {x, w, b}));
  EXPECT_TRUE(gradcheck([](const V& v) { return linear(v[0], v[1], Tensor()); }, {x, w}));
}

// linear_leading_rows on the first r of L rows per item gives linear's output rows and, for an
// output gradient that is 0 on the other rows, linear's input, weight and bias gradients bit for
// bit. The sizes put the 3 x 300 rows across several of the product's K blocks, where summing
// the r rows alone would group the terms differently (nn_ast_test runs the same check on ast-tiny).
TEST(OpsLinalg, LeadingRowsLinearGivesTheFullLinearsBits) {
  const int64_t B = 3, L = 300, r = 2, in = 40, out = 24;
  Tensor x = rnd({B, L, in}, 21), w = rnd({out, in}, 22), b = rnd({out}, 23);
  for (Tensor* t : {&x, &w, &b}) t->set_requires_grad(true);
  Tensor gy = rnd({B, r, out}, 24);
  Tensor gy_full = zeros({B, L, out});
  for (int64_t i = 0; i < B; ++i)
    std::copy(gy.data() + i * r * out, gy.data() + (i + 1) * r * out, gy_full.data() + i * L * out);
  Tensor y_full = linear(x, w, b);
  y_full.backward(gy_full);
  const std::vector<float> gx_full = x.grad().to_vector(), gw_full = w.grad().to_vector(), gb_full = b.grad().to_vector();
  x.zero_grad(), w.zero_grad(), b.zero_grad();

  Tensor y = linear_leading_rows(narrow(x, 1, 0, r), L, w, b);
  ASSERT_EQ(y.shape(), (Shape{B, r, out}));
  EXPECT_EQ(y.to_vector(), narrow(y_full.detach(), 1, 0, r).to_vector());
  y.backward(gy);
  EXPECT_EQ(w.grad().to_vector(), gw_full);
  EXPECT_EQ(b.grad().to_vector(), gb_full);
  EXPECT_EQ(x.grad().to_vector(), gx_full);  // 0 on the other rows, as linear's
  EXPECT_TRUE(gradcheck([](const V& v) { return linear_leading_rows(v[0], 5, v[1], v[2]); },
                        {rnd({2, 3, 5}, 25), rnd({4, 5}, 26), rnd({4}, 27)}));
  EXPECT_THROW(linear_leading_rows(zeros({2, 3, 5}), 2, zeros({4, 5}), Tensor()), Error);  // 3 rows of 2
  EXPECT_THROW(linear_leading_rows(zeros({6, 5}), 3, zeros({4, 5}), Tensor()), Error);     // not (B, r, in)
  EXPECT_THROW(linear_leading_rows(zeros({2, 3, 5}), 0, zeros({4, 5}), Tensor()), Error);
}

TEST(OpsLinalg, Errors) {
  try {
    matmul(zeros({2, 3}), zeros({4, 5}));
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "matmul: shapes (2,3) and (4,5) have mismatched inner dims");
  }
  EXPECT_THROW(matmul(zeros({2, 2, 3}), zeros({3, 2, 3, 4})), Error);
  EXPECT_THROW(matmul(zeros({3}), zeros({3, 4})), Error);
  EXPECT_THROW(linear(zeros({2, 3}), zeros({4, 5}), Tensor()), Error);
  EXPECT_THROW(linear(zeros({2, 5}), zeros({4, 5}), zeros({3})), Error);
}

TEST(OpsLinalg, OneAndTwoThreadsAgree) {
  Tensor x = rnd({64, 200}, 17), w = rnd({96, 200}, 18), b = rnd({96}, 19);
  auto run = [&] {
    Tensor xs = x.detach().set_requires_grad(), ws = w.detach().set_requires_grad();
    Tensor y = linear(xs, ws, b);
    sum(mul(y, y)).backward();
    return std::make_tuple(y.to_vector(), xs.grad().to_vector(), ws.grad().to_vector());
  };
  set_num_threads(1);
  const auto one = run();
  set_num_threads(2);
  const auto two = run();
  set_num_threads(0);
  // Eigen splits the output among threads, never the K sum: results are bitwise equal.
  EXPECT_EQ(std::get<0>(one), std::get<0>(two));
  EXPECT_EQ(std::get<1>(one), std::get<1>(two));
  EXPECT_EQ(std::get<2>(one), std::get<2>(two));
}

// LinearPrecision::kFloat32 under --matmul-precision medium: the output and both gradients are
// float32's bits (the same call at kHighest), while the default linear at medium differs from
// them (its products round to bfloat16), so the option is what keeps them. Shapes of the policy's
// low-dim encoder (64 rows of 192 AST-embedding values to 32).
TEST(OpsLinalg, Float32LinearKeepsFloat32UnderMediumPrecision) {
  if (!kernels::bf16_matmul_available()) GTEST_SKIP() << "this build has no AVX512_BF16";
  const Tensor x0 = rnd({64, 192}, 11), w0 = rnd({32, 192}, 12), b0 = rnd({32}, 13), g0 = rnd({64, 32}, 14);
  struct Result {
    std::vector<float> y, gx, gw, gb;
  };
  const auto run = [&](kernels::MatmulPrecision p, LinearPrecision lp) {
    const kernels::MatmulPrecisionScope scope(p);
    Tensor x = x0.clone(), w = w0.clone(), b = b0.clone();
    x.set_requires_grad(), w.set_requires_grad(), b.set_requires_grad();
    Tensor y = linear(x, w, b, lp);
    sum(mul(y, g0)).backward();
    return Result{y.to_vector(), x.grad().to_vector(), w.grad().to_vector(), b.grad().to_vector()};
  };
  const Result ref = run(kernels::MatmulPrecision::kHighest, LinearPrecision::kMatmulPrecision);
  const Result kept = run(kernels::MatmulPrecision::kMedium, LinearPrecision::kFloat32);
  const Result medium = run(kernels::MatmulPrecision::kMedium, LinearPrecision::kMatmulPrecision);
  EXPECT_EQ(kept.y, ref.y);
  EXPECT_EQ(kept.gx, ref.gx);
  EXPECT_EQ(kept.gw, ref.gw);
  EXPECT_EQ(kept.gb, ref.gb);
  EXPECT_NE(medium.y, ref.y);
  EXPECT_NE(medium.gx, ref.gx);
  EXPECT_NE(medium.gw, ref.gw);
}
