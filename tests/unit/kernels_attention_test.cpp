// Fused attention (blocked, online softmax) against the naive full-matrix twin on shapes that
// cross the tile sizes (Lq, Lk not multiples of 64/128/256, Lq != Lk, D != Dv), skipped
// gradients, and 1 vs 2 threads (bitwise: every tile is computed identically).
#include "ipress/kernels/attention.h"
#include "ipress/kernels/naive.h"

#include <cmath>

#include "ipress/base/error.h"
#include "unit/kernels_test_util.h"

namespace ipress::kernels {
namespace {
using test::all_close;
using test::random_vec;

// float32 tiles vs double reference: rtol 1e-4 plus 1e-4 * max(max|ref|, 1) (inputs are O(1);
// with a single key dq and dk are exactly 0 and the fast result is round-off, hence the floor).
constexpr double kRtol = 1e-4, kAtolRel = 1e-4, kFloor = 1.0;

struct Res {
  std::vector<float> out, lse, dq, dk, dv;
};

Res run(int64_t BH, int64_t Lq, int64_t Lk, int64_t D, int64_t Dv, bool naive, uint64_t seed) {
  const float scale = 1.0f / std::sqrt(float(D));
  const auto q = random_vec(BH * Lq * D, seed, -2, 2), k = random_vec(BH * Lk * D, seed + 1, -2, 2);
  const auto v = random_vec(BH * Lk * Dv, seed + 2), dout = random_vec(BH * Lq * Dv, seed + 3);
  Res r;
  r.out.assign(BH * Lq * Dv, 0);
  r.lse.assign(BH * Lq, 0);
  r.dq.assign(q.size(), -5);
  r.dk.assign(k.size(), -5);
  r.dv.assign(v.size(), -5);
  if (naive) {
    sdpa_forward_naive(BH, Lq, Lk, D, Dv, scale, q.data(), k.data(), v.data(), r.out.data(),
                       r.lse.data());
    sdpa_backward_naive(BH, Lq, Lk, D, Dv, scale, q.data(), k.data(), v.data(), r.out.data(),
                        r.lse.data(), dout.data(), r.dq.data(), r.dk.data(), r.dv.data());
  } else {
    sdpa_forward(BH, Lq, Lk, D, Dv, scale, q.data(), k.data(), v.data(), r.out.data(),
                 r.lse.data());
    sdpa_backward(BH, Lq, Lk, D, Dv, scale, q.data(), k.data(), v.data(), r.out.data(),
                  r.lse.data(), dout.data(), r.dq.data(), r.dk.data(), r.dv.data());
  }
  return r;
}

TEST(KernelsAttention, MatchesNaive) {
  struct Case {
    int64_t BH, Lq, Lk, D, Dv;
  };
  const Case cases[] = {{1, 1, 1, 4, 4},    {3, 5, 7, 8, 6},     {2, 70, 300, 16, 12},
                        {1, 130, 129, 32, 32}, {3, 65, 257, 8, 16}};
  uint64_t seed = 40;
  for (const auto& c : cases) {
    const auto a = run(c.BH, c.Lq, c.Lk, c.D, c.Dv, false, seed);
    const auto b = run(c.BH, c.Lq, c.Lk, c.D, c.Dv, true, seed);
    const std::string what = "case #" + std::to_string(&c - cases);
    EXPECT_TRUE(all_close(a.out, b.out, kRtol, kAtolRel, kFloor)) << what << " out";
    EXPECT_TRUE(all_close(a.lse, b.lse, kRtol, kAtolRel, kFloor)) << what << " lse";
    EXPECT_TRUE(all_close(a.dq, b.dq, kRtol, kAtolRel, kFloor)) << what << " dq";
    EXPECT_TRUE(all_close(a.dk, b.dk, kRtol, kAtolRel, kFloor)) << what << " dk";
    EXPECT_TRUE(all_close(a.dv, b.dv, kRtol, kAtolRel, kFloor)) << what << " dv";
    seed += 10;
  }
}

// (B, L, H * D) rows with `pad` unused floats after the heads -> (B * H, L, D) packed.
std::vector<float> to_packed(const std::vector<float>& x, int64_t B, int64_t L, int64_t H,
                             int64_t D, int64_t ld) {
  std::vector<float> out(B * H * L * D);
  for (int64_t b = 0; b < B; ++b)
    for (int64_t h = 0; h < H; ++h)
      for (int64_t i = 0; i < L; ++i)
        for (int64_t e = 0; e < D; ++e)
          out[((b * H + h) * L + i) * D + e] = x[(b * L + i) * ld + h * D + e];
  return out;
}

// Heads side by side in each row (SdpaLayout) give the bits of the same slices packed, and the
// padding past the heads is neither read nor written.
TEST(KernelsAttention, HeadsLayoutEqualsPackedSlices) {
  const int64_t B = 2, H = 3, Lq = 70, Lk = 130, D = 16, Dv = 8, pad = 5;
  const int64_t ldq = H * D + pad, ldk = H * D + pad + 2, ldv = H * Dv + pad, ldo = H * Dv + pad;
  const float scale = 0.3f, sentinel = -7.f;
  const auto q = random_vec(B * Lq * ldq, 1, -2, 2), k = random_vec(B * Lk * ldk, 2, -2, 2);
  const auto v = random_vec(B * Lk * ldv, 3), dout = random_vec(B * Lq * ldo, 4);
  const SdpaLayout layout{H, ldq, ldk, ldv, ldo};
  std::vector<float> out(B * Lq * ldo, sentinel), lse(B * H * Lq);
  std::vector<float> dq(q.size(), sentinel), dk(k.size(), sentinel), dv(v.size(), sentinel);
  sdpa_forward(B * H, Lq, Lk, D, Dv, scale, q.data(), k.data(), v.data(), out.data(), lse.data(),
               layout);
  sdpa_backward(B * H, Lq, Lk, D, Dv, scale, q.data(), k.data(), v.data(), out.data(),
                lse.data(), dout.data(), dq.data(), dk.data(), dv.data(), layout);

  const auto pq = to_packed(q, B, Lq, H, D, ldq), pk = to_packed(k, B, Lk, H, D, ldk);
  const auto pv = to_packed(v, B, Lk, H, Dv, ldv), pdout = to_packed(dout, B, Lq, H, Dv, ldo);
  std::vector<float> pout(pdout.size()), plse(lse.size()), pdq(pq.size()), pdk(pk.size()),
      pdv(pv.size());
  sdpa_forward(B * H, Lq, Lk, D, Dv, scale, pq.data(), pk.data(), pv.data(), pout.data(),
               plse.data());
  sdpa_backward(B * H, Lq, Lk, D, Dv, scale, pq.data(), pk.data(), pv.data(), pout.data(),
                plse.data(), pdout.data(), pdq.data(), pdk.data(), pdv.data());

  EXPECT_TRUE(test::bitwise_equal(to_packed(out, B, Lq, H, Dv, ldo), pout));
  EXPECT_TRUE(test::bitwise_equal(lse, plse));
  EXPECT_TRUE(test::bitwise_equal(to_packed(dq, B, Lq, H, D, ldq), pdq));
  EXPECT_TRUE(test::bitwise_equal(to_packed(dk, B, Lk, H, D, ldk), pdk));
  EXPECT_TRUE(test::bitwise_equal(to_packed(dv, B, Lk, H, Dv, ldv), pdv));
  auto padding_untouched = [&](const std::vector<float>& x, int64_t width, int64_t ld) {
    for (size_t i = 0; i < x.size(); ++i)
      if (int64_t(i) % ld >= width && x[i] != sentinel) return false;
    return true;
  };
  EXPECT_TRUE(padding_untouched(out, H * Dv, ldo));
  EXPECT_TRUE(padding_untouched(dq, H * D, ldq));
  EXPECT_TRUE(padding_untouched(dk, H * D, ldk));
  EXPECT_TRUE(padding_untouched(dv, H * Dv, ldv));
  // A stride too short for the heads, or slices that are not whole heads, are refused.
  SdpaLayout short_rows = layout;
  short_rows.ldq = H * D - 1;
  EXPECT_THROW(sdpa_forward(B * H, Lq, Lk, D, Dv, scale, q.data(), k.data(), v.data(), out.data(),
                            nullptr, short_rows),
               Error);
  EXPECT_THROW(sdpa_forward(B * H + 1, Lq, Lk, D, Dv, scale, q.data(), k.data(), v.data(),
                            out.data(), nullptr, layout),
               Error);
}

TEST(KernelsAttention, SkippedGradientsAndErrors) {
  const int64_t BH = 2, L = 40, D = 8;
  const auto full = run(BH, L, L, D, D, false, 7);
  const auto q = random_vec(BH * L * D, 7, -2, 2), k = random_vec(BH * L * D, 8, -2, 2);
  const auto v = random_vec(BH * L * D, 9), dout = random_vec(BH * L * D, 10);
  std::vector<float> dk(k.size());
  sdpa_backward(BH, L, L, D, D, 1.0f / std::sqrt(float(D)), q.data(), k.data(), v.data(),
                full.out.data(), full.lse.data(), dout.data(), nullptr, dk.data(), nullptr);
  EXPECT_TRUE(test::bitwise_equal(dk, full.dk));
  EXPECT_THROW(sdpa_forward(BH, 0, L, D, D, 1.0f, q.data(), k.data(), v.data(), dk.data(), nullptr),
               Error);
}

TEST(KernelsAttention, OneThreadEqualsTwoThreads) {
  Res one, two;
  test::with_threads(1, [&] { one = run(4, 100, 100, 32, 32, false, 3); });
  test::with_threads(2, [&] { two = run(4, 100, 100, 32, 32, false, 3); });
  EXPECT_TRUE(test::bitwise_equal(one.out, two.out));
  EXPECT_TRUE(test::bitwise_equal(one.lse, two.lse));
  EXPECT_TRUE(test::bitwise_equal(one.dq, two.dq));
  EXPECT_TRUE(test::bitwise_equal(one.dk, two.dk));
  EXPECT_TRUE(test::bitwise_equal(one.dv, two.dv));
}

}  // namespace
}  // namespace ipress::kernels
