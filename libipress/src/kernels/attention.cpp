// Fused attention, flash-style: scores are formed one (query block x key block) tile at a time
// with an online softmax (running max m and normaliser l per query row), so no Lq x Lk matrix
// is ever held. Forward is parallel over (slice, query block) tasks; backward over slices
// (each slice's dq, dk, dv are owned by one thread). Every tile is computed the same way for any
// thread count, so results are bitwise identical across thread counts.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "check.h"
#include "ipress/kernels/attention.h"
#include "ipress/kernels/gemm.h"
#include "parallel.h"
#include "parallel_sum.h"
#include "vexp.h"
#include "workspace.h"

namespace ipress::kernels {
namespace {

constexpr int64_t kBq = 140;  // query rows per tile: 10 micro-tiles of 14 rows (350 = 140 + 140 + 70)
constexpr int64_t kBk = 384;  // keys per tile (forward; AST's 350 tokens fit one tile)
constexpr int64_t kBkBwd = 128;

void check_sdpa(const char* op, int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv) {
  detail::require(BH > 0 && Lq > 0 && Lk > 0 && D > 0 && Dv > 0,
                  std::string(op) + ": bad shape BH=" + std::to_string(BH) + " Lq=" +
                      std::to_string(Lq) + " Lk=" + std::to_string(Lk) + " D=" +
                      std::to_string(D) + " Dv=" + std::to_string(Dv));
}

int threads(double flops) { return detail::threads_for(flops, 2.0e6); }

// Row strides and slice offsets of one operand under a layout.
struct Operand {
  int64_t ld, rows, width, heads;
  // Offset of slice s's first row.
  int64_t slice(int64_t s) const { return (s / heads) * rows * ld + (s % heads) * width; }
};

struct Operands {
  Operand q, k, v, o;
  Operands(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, const SdpaLayout& l) {
    const int64_t H = l.heads;
    detail::require(H >= 1 && BH % H == 0,
                    "sdpa: " + std::to_string(BH) + " slices are not a multiple of " +
                        std::to_string(H) + " heads");
    q = {l.ldq ? l.ldq : D, Lq, D, H};
    k = {l.ldk ? l.ldk : D, Lk, D, H};
    v = {l.ldv ? l.ldv : Dv, Lk, Dv, H};
    o = {l.ldo ? l.ldo : Dv, Lq, Dv, H};
    for (const Operand* a : {&q, &k, &v, &o})
      detail::require(a->ld >= a->width * H,
                      "sdpa: row stride " + std::to_string(a->ld) + " is shorter than " +
                          std::to_string(H) + " heads of " + std::to_string(a->width));
  }
};

}  // namespace

void sdpa_forward(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                  const float* q, const float* k, const float* v, float* out, float* lse,
                  const SdpaLayout& layout) {
  check_sdpa("sdpa_forward", BH, Lq, Lk, D, Dv);
  const Operands op(BH, Lq, Lk, D, Dv, layout);
  const int64_t ldq = op.q.ld, ldk = op.k.ld, ldv = op.v.ld, ldo = op.o.ld;
  const int64_t qblocks = (Lq + kBq - 1) / kBq;
  const double flops = 2.0 * BH * Lq * Lk * (D + Dv);
  detail::parallel_for(threads(flops), BH * qblocks, [&](int64_t task) {
    const int64_t b = task / qblocks, i0 = (task % qblocks) * kBq, bq = std::min(kBq, Lq - i0);
    const float* Q = q + op.q.slice(b) + i0 * ldq;
    const float* K = k + op.k.slice(b);
    const float* V = v + op.v.slice(b);
    float* O = out + op.o.slice(b) + i0 * ldo;
    const int64_t bk_max = std::min(kBk, Lk);
    float* S = detail::workspace(detail::Slot::kTemp, static_cast<std::size_t>(kBq * bk_max));
    float m[kBq], l[kBq];
    for (int64_t r = 0; r < bq; ++r) {
      m[r] = -std::numeric_limits<float>::infinity();
      l[r] = 0.0f;
    }
    for (int64_t j0 = 0; j0 < Lk; j0 += kBk) {
      const int64_t bk = std::min(kBk, Lk - j0);
      gemm_serial(false, true, bq, bk, D, scale, Q, ldq, K + j0 * ldk, ldk, 0.0f, S, bk);
      for (int64_t r = 0; r < bq; ++r) {
        float* Sr = S + r * bk;
        const float mx = std::max(m[r], detail::max_of(Sr, bk));
        const float corr = j0 == 0 ? 0.0f : std::exp(m[r] - mx);
        l[r] = l[r] * corr + detail::exp_shifted(Sr, bk, mx, Sr);
        m[r] = mx;
        if (j0 > 0 && corr != 1.0f) {
          float* Or = O + r * ldo;
          for (int64_t e = 0; e < Dv; ++e) Or[e] *= corr;
        }
      }
      gemm_serial(false, false, bq, Dv, bk, 1.0f, S, bk, V + j0 * ldv, ldv, j0 == 0 ? 0.0f : 1.0f,
                  O, ldo);
    }
    for (int64_t r = 0; r < bq; ++r) {
      const float inv = 1.0f / l[r];
      float* Or = O + r * ldo;
      for (int64_t e = 0; e < Dv; ++e) Or[e] *= inv;
      if (lse) lse[b * Lq + i0 + r] = m[r] + std::log(l[r]);
    }
  });
}

void sdpa_backward(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, float scale,
                   const float* q, const float* k, const float* v, const float* out,
                   const float* lse, const float* dout, float* dq, float* dk, float* dv,
                   const SdpaLayout& layout) {
  check_sdpa("sdpa_backward", BH, Lq, Lk, D, Dv);
  const Operands op(BH, Lq, Lk, D, Dv, layout);
  const int64_t ldq = op.q.ld, ldk = op.k.ld, ldv = op.v.ld, ldo = op.o.ld;
  detail::require(out != nullptr && lse != nullptr && dout != nullptr,
                  "sdpa_backward: out, lse and dout are required");
  if (!dq && !dk && !dv) return;
  const double flops = 2.0 * BH * Lq * Lk * (2 * D + 3 * Dv);
  detail::parallel_for(threads(flops), BH, [&](int64_t b) {
    const float* Q = q + op.q.slice(b);
    const float* K = k + op.k.slice(b);
    const float* V = v + op.v.slice(b);
    const float* O = out + op.o.slice(b);
    const float* dO = dout + op.o.slice(b);
    const float* L = lse + b * Lq;
    float* dQ = dq ? dq + op.q.slice(b) : nullptr;
    float* dK = dk ? dk + op.k.slice(b) : nullptr;
    float* dV = dv ? dv + op.v.slice(b) : nullptr;
    const int64_t bk_max = std::min(kBkBwd, Lk);
    float* P = detail::workspace(detail::Slot::kTemp, static_cast<std::size_t>(kBq * bk_max));
    float* dP = detail::workspace(detail::Slot::kGrad, static_cast<std::size_t>(kBq * bk_max));
    float* rowdot = detail::workspace(detail::Slot::kCol, static_cast<std::size_t>(Lq));
    // rowdot_i = dout_i . out_i = sum_j P_ij dP_ij (the softmax-backward correction term)
    for (int64_t i = 0; i < Lq; ++i) {
      float s = 0.0f;
      for (int64_t e = 0; e < Dv; ++e) s += dO[i * ldo + e] * O[i * ldo + e];
      rowdot[i] = s;
    }
    if (dQ)
      for (int64_t i = 0; i < Lq; ++i) std::fill(dQ + i * ldq, dQ + i * ldq + D, 0.0f);
    for (int64_t j0 = 0; j0 < Lk; j0 += kBkBwd) {
      const int64_t bk = std::min(kBkBwd, Lk - j0);
      const float* Kj = K + j0 * ldk;
      const float* Vj = V + j0 * ldv;
      for (int64_t i0 = 0; i0 < Lq; i0 += kBq) {
        const int64_t bq = std::min(kBq, Lq - i0);
        const float* Qi = Q + i0 * ldq;
        const float* dOi = dO + i0 * ldo;
        const float beta = i0 == 0 ? 0.0f : 1.0f;
        gemm_serial(false, true, bq, bk, D, scale, Qi, ldq, Kj, ldk, 0.0f, P, bk);
        for (int64_t r = 0; r < bq; ++r) detail::exp_shifted(P + r * bk, bk, L[i0 + r], P + r * bk);
        if (dV)
          gemm_serial(true, false, bk, Dv, bq, 1.0f, P, bk, dOi, ldo, beta, dV + j0 * ldv, ldv);
        if (!dQ && !dK) continue;
        gemm_serial(false, true, bq, bk, Dv, 1.0f, dOi, ldo, Vj, ldv, 0.0f, dP, bk);
        for (int64_t r = 0; r < bq; ++r) {
          const float c = rowdot[i0 + r];
          float* pr = P + r * bk;
          float* dpr = dP + r * bk;
#pragma omp simd
          for (int64_t j = 0; j < bk; ++j) dpr[j] = pr[j] * (dpr[j] - c);  // dS
        }
        if (dK)
          gemm_serial(true, false, bk, D, bq, scale, dP, bk, Qi, ldq, beta, dK + j0 * ldk, ldk);
        if (dQ)
          gemm_serial(false, false, bq, D, bk, scale, dP, bk, Kj, ldk, 1.0f, dQ + i0 * ldq, ldq);
      }
    }
  });
}

}  // namespace ipress::kernels
