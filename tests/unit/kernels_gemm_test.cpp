// gemm / gemm_batched against the double-accumulating naive twin, every transpose combination,
// odd sizes, padded leading dimensions, alpha/beta; thread-count consistency; the few-columns
// path (N <= 16, B not transposed: batch-1 conv1d) over every N and row remainder.
#include "ipress/kernels/gemm.h"
#include "ipress/kernels/naive.h"

#include <cmath>
#include <limits>

#include "ipress/base/error.h"
#include "unit/kernels_test_util.h"

namespace ipress::kernels {
namespace {
using test::all_close;
using test::random_vec;

struct Case {
  int64_t M, N, K;
};

void run_case(bool ta, bool tb, Case c, float alpha, float beta, int64_t pad, uint64_t seed) {
  test::expect_gemm_matches_naive(ta, tb, c.M, c.N, c.K, alpha, beta, pad, seed,
                                  [](const std::vector<float>& v) { return v; });
}

TEST(KernelsGemm, MatchesNaiveAllTransposes) {
  const Case cases[] = {{1, 1, 1}, {7, 5, 3}, {33, 17, 65}, {64, 130, 31}, {129, 67, 257}};
  uint64_t seed = 1;
  for (bool ta : {false, true})
    for (bool tb : {false, true})
      for (const Case& c : cases) {
        run_case(ta, tb, c, 1.0f, 0.0f, 0, seed++);
        run_case(ta, tb, c, -0.5f, 1.0f, 3, seed++);
        run_case(ta, tb, c, 2.0f, 0.25f, 1, seed++);
      }
}

// Few columns go through gemm_small_n (B not transposed: N <= 16 with A transposed, N <= 8
// without; row blocks of 1-4 / 16-64 with remainders, k tails): every N in 1..17 (past the limits
// = Eigen again), both transposes, M covering each remainder, K with and without a 16-tail.
TEST(KernelsGemm, FewColumnsMatchNaive) {
  uint64_t seed = 100;
  for (int64_t N = 1; N <= 17; ++N)
    for (int64_t M : {1, 3, 13, 16, 29, 64})
      for (bool ta : {false, true}) {
        run_case(ta, false, {M, N, 37}, 1.0f, 0.0f, 0, seed++);
        run_case(ta, false, {M, N, 5}, -0.5f, 1.0f, 3, seed++);
      }
  run_case(false, false, {256, 16, 1280}, 1.0f, 0.0f, 0, seed++);  // a quick U-Net conv, K = 256 x 5
  run_case(true, false, {1024, 4, 256}, 0.5f, 0.25f, 1, seed++);   // an up-sampling conv-transpose
}

// The few-columns kernel sums each element in its own accumulator, in k order: the bits of an
// element do not depend on its row block, its column group or the block height, so every element
// of an (M, N) product equals the (1, 1) product of its row and column, bit for bit. M covers
// each block remainder (blocks of 6-8 rows), N both column groups (N > 4 runs columns 0-3 and
// then 4..N-1), K with and without a 16-tail, alpha and beta != 0.
TEST(KernelsGemm, FewColumnsSumEachElementAlone) {
  uint64_t seed = 300;
  for (int64_t N = 1; N <= 8; ++N)
    for (int64_t M : {1, 5, 7, 8, 13, 50})
      for (int64_t K : {5, 37, 64}) {
        const auto A = random_vec(M * K, seed++), B = random_vec(K * N, seed++);
        const auto C0 = random_vec(M * N, seed++);
        std::vector<float> C = C0;
        gemm(false, false, M, N, K, -0.5f, A.data(), K, B.data(), N, 0.25f, C.data(), N);
        std::vector<float> alone = C0;
        for (int64_t i = 0; i < M; ++i)
          for (int64_t j = 0; j < N; ++j)
            gemm(false, false, 1, 1, K, -0.5f, A.data() + i * K, K, B.data() + j, N, 0.25f,
                 &alone[static_cast<size_t>(i * N + j)], 1);
        ASSERT_TRUE(test::bitwise_equal(C, alone)) << "M " << M << " N " << N << " K " << K;
      }
}

// The few-columns path with beta == 0 must not read C either (NaN in C stays out of the result).
TEST(KernelsGemm, FewColumnsBetaZeroIgnoresGarbage) {
  const int64_t M = 21, N = 7, K = 9;
  const auto A = random_vec(M * K, 7), B = random_vec(K * N, 8);
  std::vector<float> C(M * N, std::numeric_limits<float>::quiet_NaN()), C_ref(M * N, 0.0f);
  gemm(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f, C.data(), N);
  gemm_naive(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f, C_ref.data(), N);
  EXPECT_TRUE(all_close(C, C_ref, 1e-5, 1e-5));
}

TEST(KernelsGemm, BetaZeroIgnoresGarbageInC) {
  const int64_t M = 9, N = 11, K = 13;
  const auto A = random_vec(M * K, 5), B = random_vec(K * N, 6);
  std::vector<float> C(M * N, std::numeric_limits<float>::quiet_NaN()), C_ref(M * N, 0.0f);
  gemm(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f, C.data(), N);
  gemm_naive(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f, C_ref.data(), N);
  EXPECT_TRUE(all_close(C, C_ref, 1e-5, 1e-5));
}

TEST(KernelsGemm, ZeroKScalesC) {
  std::vector<float> C = {1, 2, 3, 4};
  gemm(false, false, 2, 2, 0, 1.0f, nullptr, 1, nullptr, 2, 0.5f, C.data(), 2);
  EXPECT_EQ(C, (std::vector<float>{0.5f, 1.0f, 1.5f, 2.0f}));
}

TEST(KernelsGemm, BadStridesThrow) {
  std::vector<float> a(16), b(16), c(16);
  EXPECT_THROW(gemm(false, false, 4, 4, 4, 1.0f, a.data(), 3, b.data(), 4, 0.0f, c.data(), 4),
               Error);
  EXPECT_THROW(gemm(false, false, -1, 4, 4, 1.0f, a.data(), 4, b.data(), 4, 0.0f, c.data(), 4),
               Error);
}

TEST(KernelsGemm, BatchedMatchesNaive) {
  for (int64_t count : {1, 3, 8}) {
    const int64_t M = 19, N = 23, K = 29;
    for (bool ta : {false, true})
      for (bool tb : {false, true}) {
        const int64_t sa = M * K + 5, sb = K * N + 7, sc = M * N + 2;
        const auto A = random_vec(count * sa, 11), B = random_vec(count * sb, 12);
        auto C = random_vec(count * sc, 13);
        auto C_ref = C;
        gemm_batched(ta, tb, count, M, N, K, 0.75f, A.data(), ta ? M : K, sa, B.data(),
                     tb ? K : N, sb, 0.5f, C.data(), N, sc);
        gemm_batched_naive(ta, tb, count, M, N, K, 0.75f, A.data(), ta ? M : K, sa, B.data(),
                           tb ? K : N, sb, 0.5f, C_ref.data(), N, sc);
        EXPECT_TRUE(all_close(C, C_ref, 1e-4, 1e-4)) << "count " << count;
      }
  }
}

// gemm_bias is, bit for bit, C filled with the bias rows and gemm with beta = 1, on every path:
// packed (several K blocks, partial tiles), few columns, a single row, K = 0, and at kMedium.
// Nothing past N in a padded row of C is written.
TEST(KernelsGemm, BiasEqualsFilledCWithBetaOne) {
  const Case cases[] = {{37, 45, 600}, {64, 32, 17}, {2, 2, 1}, {50, 9, 40}, {1, 70, 33}, {5, 6, 0}};
  uint64_t seed = 300;
  for (const MatmulPrecision precision : {MatmulPrecision::kHighest, MatmulPrecision::kMedium}) {
    const MatmulPrecisionScope scope(precision);
    for (const Case& c : cases)
      for (const bool ta : {false, true})
        for (const bool tb : {false, true}) {
          const int64_t pad = 3, lda = (ta ? c.M : c.K) + pad, ldb = (tb ? c.K : c.N) + pad;
          const int64_t ldc = c.N + pad;
          const auto A = random_vec((ta ? c.K : c.M) * lda, seed);
          const auto B = random_vec((tb ? c.N : c.K) * ldb, seed + 1);
          const auto bias = random_vec(c.N, seed + 2);
          std::vector<float> C(c.M * ldc, -9.f), ref(c.M * ldc, -9.f);
          for (int64_t i = 0; i < c.M; ++i) std::copy(bias.begin(), bias.end(), ref.begin() + i * ldc);
          gemm_bias(ta, tb, c.M, c.N, c.K, 0.7f, A.data(), lda, B.data(), ldb, bias.data(), C.data(), ldc);
          gemm(ta, tb, c.M, c.N, c.K, 0.7f, A.data(), lda, B.data(), ldb, 1.0f, ref.data(), ldc);
          EXPECT_TRUE(test::bitwise_equal(C, ref))
              << to_string(precision) << " ta=" << ta << " tb=" << tb << " M=" << c.M
              << " N=" << c.N << " K=" << c.K;
          seed += 3;
        }
  }
  std::vector<float> a(4), b(4), c(4);
  EXPECT_THROW(gemm_bias(false, false, 2, 2, 2, 1.f, a.data(), 2, b.data(), 2, nullptr, c.data(), 2),
               Error);
}

// A^T B over groups of `full` rows of which only the first r are stored: the bits of gemm on the
// zero-padded matrices. Layouts put the stored rows in one K block, in many (K up to 3088, the
// AST's batch of 8 x 386 tokens: 13 blocks), straddling a block edge (r = 5 with full = 129 puts
// rows across 256-row edges) and with no padding (r = full); padded leading dimensions, alpha,
// beta, 1 and 2 threads, both precisions (bfloat16: the padded copies' product).
TEST(KernelsGemm, LeadingRowsAmongZerosGiveThePaddedProductsBits) {
  struct Layout {
    int64_t M, N, items, r, full;
  };
  const Layout layouts[] = {{192, 192, 8, 2, 386}, {40, 768, 8, 2, 386}, {37, 45, 3, 2, 7},
                            {64, 33, 6, 5, 129},   {30, 70, 4, 9, 9},    {17, 20, 1, 1, 300}};
  uint64_t seed = 700;
  for (const MatmulPrecision precision : {MatmulPrecision::kHighest, MatmulPrecision::kMedium})
    for (const bool float32_only : {false, true})
      for (const Layout& l : layouts)
        for (const float beta : {0.0f, 0.5f})
          for (const int threads : {1, 2}) {
            const MatmulPrecisionScope scope(precision);
            const int64_t lda = l.M + 3, ldb = l.N + 1, ldc = l.N + 2, stored = l.items * l.r;
            const int64_t K = l.items * l.full;
            const auto A = random_vec(stored * lda, seed), B = random_vec(stored * ldb, seed + 1);
            std::vector<float> ap(K * lda, 0.0f), bp(K * ldb, 0.0f);
            for (int64_t g = 0; g < l.items; ++g)
              for (int64_t i = 0; i < l.r; ++i) {
                std::copy_n(A.begin() + (g * l.r + i) * lda, lda, ap.begin() + (g * l.full + i) * lda);
                std::copy_n(B.begin() + (g * l.r + i) * ldb, ldb, bp.begin() + (g * l.full + i) * ldb);
              }
            const auto c0 = random_vec(l.M * ldc, seed + 2);
            std::vector<float> C = c0, ref = c0;
            test::with_threads(threads, [&] {
              gemm_tn_leading_rows(l.M, l.N, l.items, l.r, l.full, 0.7f, A.data(), lda, B.data(), ldb, beta,
                                   C.data(), ldc, float32_only);
              (float32_only ? gemm_float32 : gemm)(true, false, l.M, l.N, K, 0.7f, ap.data(), lda, bp.data(),
                                                   ldb, beta, ref.data(), ldc);
            });
            EXPECT_TRUE(test::bitwise_equal(C, ref))
                << to_string(precision) << " float32_only=" << float32_only << " M=" << l.M << " N=" << l.N
                << " " << l.items << " x " << l.r << " of " << l.full << " beta=" << beta << " threads=" << threads;
            seed += 3;
          }
  std::vector<float> a(8), b(8), c(4);
  EXPECT_THROW(gemm_tn_leading_rows(2, 2, 2, 3, 2, 1.f, a.data(), 2, b.data(), 2, 0.f, c.data(), 2), Error);
  EXPECT_THROW(gemm_tn_leading_rows(2, 2, 2, 1, 2, 1.f, a.data(), 1, b.data(), 2, 0.f, c.data(), 2), Error);
}

// Large enough (2*M*N*K >> 4e6 FLOP) that gemm really uses 2 threads. With the Eigen path the
// blocking depends on the thread count, so 1 vs 2 threads agree to rounding (bitwise on AVX-512
// builds, see kernels_gemm_avx512_test); a repeated run at the same thread count is bitwise
// identical.
TEST(KernelsGemm, ThreadCounts) {
  const int64_t M = 160, N = 150, K = 300;
  const auto A = random_vec(M * K, 21), B = random_vec(K * N, 22);
  std::vector<float> c1(M * N), c2(M * N), c2b(M * N);
  test::with_threads(1, [&] {
    gemm(false, true, M, N, K, 1.0f, A.data(), K, B.data(), K, 0.0f, c1.data(), N);
  });
  test::with_threads(2, [&] {
    gemm(false, true, M, N, K, 1.0f, A.data(), K, B.data(), K, 0.0f, c2.data(), N);
    gemm(false, true, M, N, K, 1.0f, A.data(), K, B.data(), K, 0.0f, c2b.data(), N);
  });
  EXPECT_TRUE(all_close(c2, c1, 1e-5, 1e-5));
  EXPECT_TRUE(test::bitwise_equal(c2, c2b));
  // Few columns: each element is one k-ordered sum, so 1 and 2 threads are bitwise equal.
  const int64_t fm = 512, fn = 16, fk = 1280;
  const auto Af = random_vec(fm * fk, 25), Bf = random_vec(fk * fn, 26);
  std::vector<float> f1(fm * fn), f2(fm * fn);
  test::with_threads(1, [&] { gemm(false, false, fm, fn, fk, 1.0f, Af.data(), fk, Bf.data(), fn, 0.0f, f1.data(), fn); });
  test::with_threads(2, [&] { gemm(false, false, fm, fn, fk, 1.0f, Af.data(), fk, Bf.data(), fn, 0.0f, f2.data(), fn); });
  EXPECT_TRUE(test::bitwise_equal(f1, f2));
  // batched, parallel over matrices: each matrix is one serial product whatever the thread
  // count, so here 1 and 2 threads are bitwise equal.
  const int64_t count = 6, m = 64, n = 64, k = 128;
  const auto Ab = random_vec(count * m * k, 23), Bb = random_vec(count * k * n, 24);
  std::vector<float> d1(count * m * n), d2(count * m * n);
  test::with_threads(1, [&] {
    gemm_batched(false, false, count, m, n, k, 1.0f, Ab.data(), k, m * k, Bb.data(), n, k * n,
                 0.0f, d1.data(), n, m * n);
  });
  test::with_threads(2, [&] {
    gemm_batched(false, false, count, m, n, k, 1.0f, Ab.data(), k, m * k, Bb.data(), n, k * n,
                 0.0f, d2.data(), n, m * n);
  });
  EXPECT_TRUE(test::bitwise_equal(d1, d2));
}

}  // namespace
}  // namespace ipress::kernels
