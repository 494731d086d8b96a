#pragma once
// Argument checks shared by the kernels (private to libipress/src/kernels).
#include <cstdint>
#include <string>

#include "ipress/base/error.h"

namespace ipress::kernels::detail {

inline void require(bool ok, const std::string& message) {
  if (!ok) throw Error(message);
}

inline void check_gemm(const char* op, bool trans_a, bool trans_b, int64_t M, int64_t N,
                       int64_t K, int64_t lda, int64_t ldb, int64_t ldc) {
  const int64_t a_cols = trans_a ? M : K;
  const int64_t b_cols = trans_b ? K : N;
  if (M < 0 || N < 0 || K < 0 || lda < a_cols || ldb < b_cols || ldc < N || lda < 1 || ldb < 1 ||
      ldc < 1)
    throw Error(std::string(op) + ": bad sizes M=" + std::to_string(M) + " N=" +
                std::to_string(N) + " K=" + std::to_string(K) + " lda=" + std::to_string(lda) +
                " ldb=" + std::to_string(ldb) + " ldc=" + std::to_string(ldc) +
                (trans_a ? " (A transposed)" : "") + (trans_b ? " (B transposed)" : ""));
}

inline void check_rows(const char* op, int64_t R, int64_t D) {
  if (R < 0 || D <= 0)
    throw Error(std::string(op) + ": bad shape (" + std::to_string(R) + "," + std::to_string(D) +
                ")");
}

}  // namespace ipress::kernels::detail
