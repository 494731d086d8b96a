// gemm at MatmulPrecision::kMedium (gemm_bf16.cpp, on AVX512_BF16 builds): against the naive
// triple loop run on the inputs rounded to bfloat16 (round to nearest even, done here bit by bit;
// the few-columns path stays float32),
// every transpose, odd sizes (odd K, several K blocks), padded strides, alpha/beta; the bfloat16
// error against float32 is present and bounded; thread-count independence; the precision switch.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "ipress/base/error.h"
#include "ipress/kernels/gemm.h"
#include "ipress/kernels/naive.h"
#include "unit/kernels_test_util.h"

namespace ipress::kernels {
namespace {
using test::all_close;
using test::random_vec;

using test::bf16_round;
using test::rounded;

TEST(KernelsGemmBf16, RoundingHelperIsNearestEven) {
  EXPECT_EQ(bf16_round(1.0f), 1.0f);
  EXPECT_EQ(bf16_round(1.0f + 0x1p-8f), 1.0f);            // a tie: down to the even mantissa
  EXPECT_EQ(bf16_round(1.0f + 3 * 0x1p-8f), 1.0f + 0x1p-6f);  // a tie: up to the even one
  EXPECT_EQ(bf16_round(1.0f + 0x1p-8f + 0x1p-20f), 1.0f + 0x1p-7f);
}

struct Case {
  int64_t M, N, K;
};

// Products of bfloat16 values are exact in float32; only the float32 sums round. Without the
// rounding of the inputs the difference would be ~2^-9 sqrt(K) relative, far above the
// tolerance. Few columns with B untransposed (N <= 16: batch-1 conv1d) stay on the float32 path.
void run_case(bool ta, bool tb, Case c, float alpha, float beta, int64_t pad, uint64_t seed) {
  const MatmulPrecisionScope medium(MatmulPrecision::kMedium);
  const bool float32_path = !tb && c.N <= 16;
  test::expect_gemm_matches_naive(ta, tb, c.M, c.N, c.K, alpha, beta, pad, seed,
                                  [&](const std::vector<float>& v) {
                                    return float32_path ? v : rounded(v);
                                  });
}

TEST(KernelsGemmBf16, MatchesNaiveOnRoundedInputs) {
  if (!bf16_matmul_available()) GTEST_SKIP() << "this build has no AVX512_BF16";
  const Case cases[] = {{2, 2, 1},     {7, 5, 3},      {5, 20, 3},    {33, 17, 65},
                        {64, 130, 31}, {129, 67, 257}, {15, 40, 1030}, {350, 96, 768}};
  uint64_t seed = 1;
  for (bool ta : {false, true})
    for (bool tb : {false, true})
      for (const Case& c : cases) {
        run_case(ta, tb, c, 1.0f, 0.0f, 0, seed++);
        run_case(ta, tb, c, -0.5f, 1.0f, 3, seed++);
        run_case(ta, tb, c, 2.0f, 0.25f, 1, seed++);
      }
}

// Against float32: the error is that of the rounded inputs, below 2^-8 of sum_k |a||b| per
// element (each input off by <= 2^-9 relative), and present (bfloat16 is really used).
TEST(KernelsGemmBf16, ErrorAgainstFloat32IsThatOfBfloat16Inputs) {
  if (!bf16_matmul_available()) GTEST_SKIP() << "this build has no AVX512_BF16";
  const int64_t M = 50, N = 70, K = 300;
  const auto A = random_vec(M * K, 31), B = random_vec(N * K, 32);
  std::vector<float> c16(M * N), c32(M * N), abs_sum(M * N);
  {
    MatmulPrecisionScope medium(MatmulPrecision::kMedium);
    gemm(false, true, M, N, K, 1.0f, A.data(), K, B.data(), K, 0.0f, c16.data(), N);
  }
  gemm_naive(false, true, M, N, K, 1.0f, A.data(), K, B.data(), K, 0.0f, c32.data(), N);
  double worst_ratio = 0.0, mean_err = 0.0;
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < N; ++j) {
      double s = 0.0;
      for (int64_t k = 0; k < K; ++k) s += std::fabs(double(A[i * K + k]) * B[j * K + k]);
      const double e = std::fabs(double(c16[i * N + j]) - c32[i * N + j]);
      worst_ratio = std::max(worst_ratio, e / s);
      mean_err += e / (M * N);
    }
  EXPECT_LT(worst_ratio, 0x1p-8);
  EXPECT_GT(mean_err, 1e-3);  // float32 alone would be ~1e-6 here
}

TEST(KernelsGemmBf16, ThreadCountsGiveIdenticalResults) {
  if (!bf16_matmul_available()) GTEST_SKIP() << "this build has no AVX512_BF16";
  MatmulPrecisionScope medium(MatmulPrecision::kMedium);
  for (bool split_rows : {false, true}) {
    const int64_t M = split_rows ? 300 : 90, N = split_rows ? 100 : 400, K = 515;
    const auto A = random_vec(M * K, 41), B = random_vec(K * N, 42);
    std::vector<float> c1(M * N), c2(M * N);
    test::with_threads(1, [&] {
      gemm(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f, c1.data(), N);
    });
    test::with_threads(2, [&] {
      gemm(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f, c2.data(), N);
    });
    EXPECT_TRUE(test::bitwise_equal(c1, c2)) << "split_rows " << split_rows;
  }
}

TEST(KernelsGemmBf16, BetaZeroIgnoresGarbageInC) {
  MatmulPrecisionScope medium(MatmulPrecision::kMedium);
  const int64_t M = 9, N = 40, K = 13;
  const auto A = random_vec(M * K, 5), B = random_vec(K * N, 6);
  std::vector<float> C(M * N, std::numeric_limits<float>::quiet_NaN()), C_ref(M * N, 0.0f);
  gemm(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f, C.data(), N);
  const auto Ar = bf16_matmul_available() ? rounded(A) : A;
  const auto Br = bf16_matmul_available() ? rounded(B) : B;
  gemm_naive(false, false, M, N, K, 1.0f, Ar.data(), K, Br.data(), N, 0.0f, C_ref.data(), N);
  EXPECT_TRUE(all_close(C, C_ref, 1e-5, 1e-5));
}

TEST(KernelsGemmBf16, PrecisionSwitchParsesAndRestores) {
  EXPECT_EQ(matmul_precision(), MatmulPrecision::kHighest);  // the default
  EXPECT_EQ(parse_matmul_precision("medium"), MatmulPrecision::kMedium);
  EXPECT_EQ(parse_matmul_precision("highest"), MatmulPrecision::kHighest);
  EXPECT_STREQ(to_string(MatmulPrecision::kMedium), "medium");
  try {
    parse_matmul_precision("bf16");
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'bf16'"), std::string::npos) << e.what();
  }
  {
    MatmulPrecisionScope medium(MatmulPrecision::kMedium);
    EXPECT_EQ(matmul_precision(), MatmulPrecision::kMedium);
  }
  EXPECT_EQ(matmul_precision(), MatmulPrecision::kHighest);
  // At kHighest the products are float32 (the float32 GEMM's own tolerance).
  const int64_t M = 33, N = 34, K = 200;
  const auto A = random_vec(M * K, 51), B = random_vec(K * N, 52);
  std::vector<float> c(M * N), c_ref(M * N);
  gemm(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f, c.data(), N);
  gemm_naive(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f, c_ref.data(), N);
  EXPECT_TRUE(all_close(c, c_ref, 1e-5, 1e-5));
}

}  // namespace
}  // namespace ipress::kernels
