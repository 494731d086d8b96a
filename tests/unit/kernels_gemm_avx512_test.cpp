// The packed AVX-512 GEMM (libipress/src/kernels/gemm_avx512.cpp, reached through kernels::gemm,
// gemm_serial and gemm_batched whenever M, N >= 2 and not "few columns with B untransposed")
// against the double-accumulating gemm_naive: every transpose, edge sizes around the 14x32
// micro-tile and the K (256) / M (336) / N (1024) blocks, padded strides, alpha/beta mixes,
// beta == 0 with NaN in C, untouched padding of C, and bitwise-equal results for 1 and 2
// threads (the K blocking depends on K only, so every element is the same ordered sum).
// Tolerance: |C - C_ref| <= 1e-5 * (|alpha| sum_k |a_ik||b_kj| + |beta||c_ij|) + 1e-30 per
// element (float round-off of a K-term sum relative to the sum of its term magnitudes).
// On a build without AVX-512 these run the Eigen path and must hold as well.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "ipress/kernels/gemm.h"
#include "ipress/kernels/naive.h"
#include "unit/kernels_test_util.h"

namespace ipress::kernels {
namespace {
using test::random_vec;

struct Shape {
  int64_t M, N, K;
};

std::vector<float> abs_of(std::vector<float> v) {
  for (auto& x : v) x = std::fabs(x);
  return v;
}

// Runs gemm (threads as set by the caller) and checks it against gemm_naive element by element
// within the bound above; padding columns of C (ldc > N) must keep their sentinel value.
void check(bool ta, bool tb, Shape s, float alpha, float beta, int64_t pad, uint64_t seed,
           bool nan_c = false) {
  const int64_t lda = (ta ? s.M : s.K) + pad, ldb = (tb ? s.K : s.N) + pad, ldc = s.N + pad;
  const auto A = random_vec((ta ? s.K : s.M) * lda, seed);
  const auto B = random_vec((tb ? s.N : s.K) * ldb, seed + 1);
  auto C = random_vec(s.M * ldc, seed + 2);
  const float sentinel = 12345.0f;
  for (int64_t i = 0; i < s.M; ++i)
    for (int64_t j = s.N; j < ldc; ++j) C[i * ldc + j] = sentinel;
  auto C_ref = C;
  auto bound = abs_of(C);  // |c_ij| before the product (beta's term of the bound)
  if (nan_c)
    for (int64_t i = 0; i < s.M; ++i)
      for (int64_t j = 0; j < s.N; ++j) C[i * ldc + j] = std::numeric_limits<float>::quiet_NaN();
  gemm(ta, tb, s.M, s.N, s.K, alpha, A.data(), lda, B.data(), ldb, beta, C.data(), ldc);
  gemm_naive(ta, tb, s.M, s.N, s.K, alpha, A.data(), lda, B.data(), ldb, beta, C_ref.data(), ldc);
  // Per-element bound: the same product on magnitudes.
  const auto absA = abs_of(A), absB = abs_of(B);
  gemm_naive(ta, tb, s.M, s.N, s.K, std::fabs(alpha), absA.data(), lda, absB.data(), ldb,
             std::fabs(beta), bound.data(), ldc);
  int64_t bad = 0;
  for (int64_t i = 0; i < s.M; ++i) {
    for (int64_t j = 0; j < ldc; ++j) {
      const int64_t e = i * ldc + j;
      const bool ok = j >= s.N ? C[e] == sentinel
                               : std::fabs(double(C[e]) - double(C_ref[e])) <=
                                     1e-5 * double(bound[e]) + 1e-30;
      if (!ok && bad++ < 3)
        ADD_FAILURE() << "ta=" << ta << " tb=" << tb << " M=" << s.M << " N=" << s.N
                      << " K=" << s.K << " alpha=" << alpha << " beta=" << beta << " pad=" << pad
                      << ": C[" << i << "," << j << "] = " << C[e] << " vs " << C_ref[e]
                      << " (bound " << bound[e] << ")";
    }
  }
}

const int64_t kEdges[] = {2, 7, 13, 14, 15, 31, 33, 65, 100};

// Each dimension over the edge sizes with the other two moderate, every transpose.
TEST(KernelsGemmAvx512, EdgeSizesAllTransposes) {
  uint64_t seed = 1;
  for (bool ta : {false, true})
    for (bool tb : {false, true})
      for (int64_t e : kEdges) {
        check(ta, tb, {e, 37, 29}, 1.0f, 0.0f, 0, seed++);
        check(ta, tb, {29, e + 16, 31}, 1.0f, 0.0f, 0, seed++);  // N > 16: not "few columns"
        check(ta, tb, {45, 47, e}, 1.0f, 0.0f, 0, seed++);
        check(ta, tb, {e, e + 17, e}, -0.5f, 1.0f, 3, seed++);
      }
  // K = 1 and a cross of odd sizes with padded strides and alpha/beta mixes.
  for (bool ta : {false, true})
    for (bool tb : {false, true}) {
      check(ta, tb, {33, 65, 1}, 1.0f, 0.0f, 0, seed++);
      check(ta, tb, {100, 33, 65}, 2.0f, 0.25f, 5, seed++);
      check(ta, tb, {31, 100, 13}, 0.75f, -1.5f, 1, seed++);
      check(ta, tb, {2, 2, 7}, 1.0f, 1.0f, 2, seed++);
      check(ta, tb, {7, 3, 100}, 1.0f, 0.0f, 0, seed++);  // 3 columns: few-column path or tile
    }
}

// Sizes that cross the blocking: K over one and two 256-deep blocks (later blocks accumulate
// into C), M over the 336-row A block, N over the 1024-column B block.
TEST(KernelsGemmAvx512, AcrossBlocks) {
  uint64_t seed = 500;
  for (bool ta : {false, true})
    for (bool tb : {false, true}) {
      check(ta, tb, {30, 40, 257}, 1.0f, 0.0f, 0, seed++);
      check(ta, tb, {17, 70, 600}, -1.0f, 0.5f, 2, seed++);
      check(ta, tb, {350, 50, 20}, 1.0f, 1.0f, 1, seed++);
      check(ta, tb, {20, 1100, 9}, 0.5f, 0.0f, 3, seed++);
    }
  check(false, true, {350, 96, 768}, 1.0f, 0.0f, 0, seed++);  // an AST projection slice
  check(true, false, {64, 80, 350}, 1.0f, 1.0f, 0, seed++);    // a weight gradient
}

// beta == 0: C is not read, so NaN in C does not reach the result, also when K spans several
// blocks (the later blocks add to what the first one wrote).
TEST(KernelsGemmAvx512, BetaZeroIgnoresNaN) {
  uint64_t seed = 900;
  for (bool ta : {false, true})
    for (bool tb : {false, true}) {
      check(ta, tb, {29, 45, 17}, 1.0f, 0.0f, 2, seed++, true);
      check(ta, tb, {15, 33, 520}, -2.0f, 0.0f, 0, seed++, true);
    }
}

// 1 and 2 threads (split of N when N >= M, of M otherwise) give bitwise-equal C; gemm_serial
// and gemm_batched give the same bits as gemm.
TEST(KernelsGemmAvx512, ThreadCountsBitwiseEqual) {
  const Shape shapes[] = {{100, 700, 300}, {700, 100, 300}, {350, 2304 / 8, 768}};
  uint64_t seed = 1000;
  for (const Shape& s : shapes)
    for (bool ta : {false, true})
      for (bool tb : {false, true}) {
        const int64_t lda = ta ? s.M : s.K, ldb = tb ? s.K : s.N;
        const auto A = random_vec(s.M * s.K, seed++), B = random_vec(s.K * s.N, seed++);
        const auto C0 = random_vec(s.M * s.N, seed++);
        auto c1 = C0, c2 = C0, cs = C0;
        test::with_threads(1, [&] {
          gemm(ta, tb, s.M, s.N, s.K, 0.5f, A.data(), lda, B.data(), ldb, 0.25f, c1.data(), s.N);
        });
        test::with_threads(2, [&] {
          gemm(ta, tb, s.M, s.N, s.K, 0.5f, A.data(), lda, B.data(), ldb, 0.25f, c2.data(), s.N);
          gemm_serial(ta, tb, s.M, s.N, s.K, 0.5f, A.data(), lda, B.data(), ldb, 0.25f,
                      cs.data(), s.N);
        });
        EXPECT_TRUE(test::bitwise_equal(c1, c2)) << "M=" << s.M << " N=" << s.N << " ta=" << ta
                                                 << " tb=" << tb;
        EXPECT_TRUE(test::bitwise_equal(c1, cs)) << "gemm_serial, M=" << s.M << " N=" << s.N;
      }
  // gemm_batched, both of its threading branches (few matrices: each split across threads;
  // many: one serial product per matrix), equals gemm on each matrix.
  for (int64_t count : {2, 6}) {
    const int64_t M = 90, N = 200, K = 300;
    const auto A = random_vec(count * M * K, seed++), B = random_vec(count * K * N, seed++);
    std::vector<float> batched(count * M * N), single(count * M * N);
    test::with_threads(2, [&] {
      gemm_batched(false, true, count, M, N, K, 1.0f, A.data(), K, M * K, B.data(), K, K * N,
                   0.0f, batched.data(), N, M * N);
    });
    test::with_threads(1, [&] {
      for (int64_t i = 0; i < count; ++i)
        gemm(false, true, M, N, K, 1.0f, A.data() + i * M * K, K, B.data() + i * K * N, K, 0.0f,
             single.data() + i * M * N, N);
    });
    EXPECT_TRUE(test::bitwise_equal(batched, single)) << "count " << count;
  }
}

// Products with few rows (M <= 96 on AVX-512 builds) read an untransposed op(B) in place
// instead of packing it; the rest pack it. Both must give the same bits: C = op(A) op(B) is
// checked against the transposed product C^T = op(B)^T op(A)^T, whose N (here > 96) rows take
// the packed path (with op(A) transposed, the transposed product's op(B) is untransposed, so
// its M must exceed 16 columns to stay off the few-column kernel: M = 2, 14, 15 only with
// op(A) = A). Every element is the same k-ordered sum either way (a*b == b*a, the K
// blocking depends on K alone, the same epilogue). Edge rows around the 14-row micro-tile, edge
// columns around the 32-column panel and the 1024-column block, K over one and two blocks,
// padded strides, alpha/beta, 1 and 2 threads.
TEST(KernelsGemmAvx512, FewRowsReadBInPlaceWithThePackedBits) {
  uint64_t seed = 2000;
  const Shape shapes[] = {{2, 100, 29},  {14, 129, 300}, {15, 1100, 17}, {64, 3888 / 8, 576},
                          {96, 200, 257}, {33, 161, 600}, {97, 130, 40}};
  for (int nt : {1, 2})
    for (const Shape& s : shapes)
      for (bool ta : {false, true}) {
        if (ta && s.M <= 16) continue;
        const int64_t pad = s.M % 3, lda = (ta ? s.M : s.K) + pad, ldb = s.N + pad;
        const auto A = random_vec((ta ? s.K : s.M) * lda, seed++);
        const auto B = random_vec(s.K * ldb, seed++);
        const auto C0 = random_vec(s.M * s.N, seed++);
        std::vector<float> c = C0, ct(C0.size());
        for (int64_t i = 0; i < s.M; ++i)
          for (int64_t j = 0; j < s.N; ++j) ct[j * s.M + i] = C0[i * s.N + j];
        test::with_threads(nt, [&] {
          gemm(ta, false, s.M, s.N, s.K, -0.75f, A.data(), lda, B.data(), ldb, 0.5f, c.data(),
               s.N);
          gemm(true, !ta, s.N, s.M, s.K, -0.75f, B.data(), ldb, A.data(), lda, 0.5f, ct.data(),
               s.M);
        });
        int64_t bad = 0;
        for (int64_t i = 0; i < s.M; ++i)
          for (int64_t j = 0; j < s.N; ++j)
            if (std::memcmp(&c[i * s.N + j], &ct[j * s.M + i], sizeof(float)) != 0 && bad++ < 3)
              ADD_FAILURE() << "M=" << s.M << " N=" << s.N << " K=" << s.K << " ta=" << ta
                            << " threads " << nt << ": C[" << i << "," << j << "] = "
                            << c[i * s.N + j] << ", transposed product " << ct[j * s.M + i];
        check(ta, false, s, 1.0f, 0.0f, pad, seed++);  // and both right, against gemm_naive
      }
}

// An untransposed A is read in place by the micro-kernel (row i's k values from A + i * lda)
// unless its row stride is a multiple of 1024 floats, where the rows would share L1 sets and A is
// packed instead. Both must give the same bits: the same A stored with lda = K + pad (in place)
// and with lda a multiple of 1024 (packed) give equal C, with op(B) packed from either
// orientation, edge rows around the 14-row tile and the 336-row block, edge columns, K over one
// and two blocks, alpha/beta, a bias, 1 and 2 threads (and the in-place one is right: check()).
TEST(KernelsGemmAvx512, RowsOfAReadInPlaceWithThePackedBits) {
  uint64_t seed = 3000;
  const Shape shapes[] = {{97, 100, 29}, {350, 129, 300}, {3088 / 8, 192, 576}, {337, 33, 257},
                          {141, 1100, 17}, {200, 40, 768}};
  for (int nt : {1, 2})
    for (const Shape& s : shapes)
      for (bool tb : {false, true})
        for (bool with_bias : {false, true}) {
          const int64_t lda_in_place = s.K + 3, lda_packed = (s.K / 1024 + 1) * 1024;
          const int64_t ldb = tb ? s.K : s.N;
          const auto A = random_vec(s.M * s.K, seed++);
          // The same A at both strides.
          auto stored = [&](int64_t lda) {
            std::vector<float> a(static_cast<size_t>(s.M * lda));
            for (int64_t i = 0; i < s.M; ++i)
              std::copy_n(A.begin() + i * s.K, s.K, a.begin() + i * lda);
            return a;
          };
          const auto a1 = stored(lda_in_place), a2 = stored(lda_packed);
          const auto B = random_vec((tb ? s.N : s.K) * ldb, seed++);
          const auto bias = random_vec(s.N, seed++);
          const auto C0 = random_vec(s.M * s.N, seed++);
          auto product = [&](const std::vector<float>& a, int64_t lda) {
            std::vector<float> c = C0;
            test::with_threads(nt, [&] {
              if (with_bias)
                gemm_bias(false, tb, s.M, s.N, s.K, 0.5f, a.data(), lda, B.data(), ldb,
                          bias.data(), c.data(), s.N);
              else
                gemm(false, tb, s.M, s.N, s.K, -0.75f, a.data(), lda, B.data(), ldb, 0.5f,
                     c.data(), s.N);
            });
            return c;
          };
          EXPECT_TRUE(test::bitwise_equal(product(a1, lda_in_place), product(a2, lda_packed)))
              << "M=" << s.M << " N=" << s.N << " K=" << s.K << " tb=" << tb << " bias "
              << with_bias << " threads " << nt;
          check(false, tb, s, 1.0f, 0.0f, 3, seed++);
        }
}

}  // namespace
}  // namespace ipress::kernels
