// diffusion/scheduler.h against closed forms: the squaredcos_cap_v2 values of the reference notes
// (given to 3 significant digits: rtol 2e-3), the telescoped product acp_t = abar((t+1)/N)/abar(0)
// (uncapped t <= 98; rtol 1e-9), DDIM timesteps, and exact reconstruction identities (when the
// predicted noise is the true one, a DDIM step lands on add_noise at the previous timestep and the
// last DDPM step returns x0; float32 tolerance 1e-5).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "ipress/base/error.h"
#include "ipress/core/ops.h"
#include "ipress/diffusion/scheduler.h"

using namespace ipress;
using namespace ipress::diffusion;

namespace {

double abar(double s) {
  const double c = std::cos((s + 0.008) / 1.008 * M_PI / 2);
  return c * c;
}

float max_abs_diff(const Tensor& a, const Tensor& b) {
  float m = 0.f;
  for (int64_t i = 0; i < a.numel(); ++i) m = std::max(m, std::fabs(a.data()[i] - b.data()[i]));
  return m;
}

}  // namespace

TEST(Scheduler, SquaredCosValuesOfTheReferenceNotes) {
  const NoiseSchedule s = squaredcos_cap_v2(100);
  ASSERT_EQ(s.num_train_timesteps(), 100);
  EXPECT_NEAR(s.betas[0], 6.31e-4, 6.31e-4 * 2e-3);
  EXPECT_NEAR(s.betas[49], 0.0306, 0.0306 * 2e-3);
  EXPECT_NEAR(s.betas[98], 0.750, 0.750 * 2e-3);
  EXPECT_DOUBLE_EQ(s.betas[99], 0.999);  // capped
  EXPECT_NEAR(s.alphas_cumprod[0], 0.99937, 1e-5);
  EXPECT_NEAR(s.alphas_cumprod[49], 0.494, 0.494 * 2e-3);
  EXPECT_NEAR(s.alphas_cumprod[99], 2.43e-7, 2.43e-7 * 5e-3);
  for (int t = 0; t <= 98; ++t)
    EXPECT_NEAR(s.alphas_cumprod[t], abar((t + 1) / 100.0) / abar(0.0), 1e-9 * s.alphas_cumprod[t] + 1e-15) << t;
}

TEST(Scheduler, DdimTimesteps) {
  DdimScheduler k16(16);
  std::vector<int64_t> want;
  for (int i = 15; i >= 0; --i) want.push_back(i * 6);
  EXPECT_EQ(k16.timesteps(), want);
  EXPECT_EQ(k16.timesteps().front(), 90);
  DdimScheduler k8(8);
  EXPECT_EQ(k8.timesteps(), (std::vector<int64_t>{84, 72, 60, 48, 36, 24, 12, 0}));
  EXPECT_EQ(DdpmScheduler().timesteps().front(), 99);
  EXPECT_EQ(DdpmScheduler().timesteps().size(), 100u);
}

TEST(Scheduler, DdimWithTrueNoiseLandsOnThePreviousNoisedSample) {
  Generator gen(3);
  Tensor x0 = uniform({2, 16, 3}, -0.9f, 0.9f, gen);
  Tensor eps = randn({2, 16, 3}, gen);
  DdimScheduler ddim(16);
  for (int64_t t : {90, 42, 6}) {
    Tensor xt = ddim.add_noise(x0, eps, {t, t});
    Tensor prev = ddim.step(eps, t, xt);
    Tensor want = ddim.add_noise(x0, eps, {t - 6, t - 6});
    EXPECT_LT(max_abs_diff(prev, want), 2e-5f) << t;
  }
  Tensor x_last = ddim.step(eps, 0, ddim.add_noise(x0, eps, {0, 0}));  // acp_prev = 1: returns x0^
  EXPECT_LT(max_abs_diff(x_last, x0), 1e-5f);
}

// use_clipped_model_output (diffusers' DDIM option): equal to the default step while x0^ stays in
// [-1, 1]; when x0^ is clipped, x_prev = sqrt(acp_prev) c + sqrt(1 - acp_prev) (x - sqrt(acp_t) c) /
// sqrt(1 - acp_t) with c = clip(x0^) (closed form in double, tolerance 1e-5).
TEST(Scheduler, DdimClippedModelOutput) {
  SchedulerOptions so;
  so.use_clipped_model_output = true;
  DdimScheduler plain(16), clipped(16, so);
  Generator gen(4);
  Tensor x0 = uniform({1, 8, 3}, -0.9f, 0.9f, gen), eps = randn({1, 8, 3}, gen);
  Tensor xt = plain.add_noise(x0, eps, {42});
  EXPECT_LT(max_abs_diff(plain.step(eps, 42, xt), clipped.step(eps, 42, xt)), 1e-5f);  // no clipping active
  Tensor x = randn({1, 8, 3}, gen, 0.f, 3.f);
  Tensor e = randn({1, 8, 3}, gen);
  const double a = clipped.schedule().alphas_cumprod[90], ap = clipped.schedule().alphas_cumprod[84];
  const Tensor got = clipped.step(e, 90, x);
  for (int64_t i = 0; i < x.numel(); ++i) {
    const double xi = x.data()[i], c = std::clamp((xi - std::sqrt(1 - a) * e.data()[i]) / std::sqrt(a), -1.0, 1.0);
    const double want = std::sqrt(ap) * c + std::sqrt(1 - ap) * (xi - std::sqrt(a) * c) / std::sqrt(1 - a);
    EXPECT_NEAR(got.data()[i], want, 1e-5) << i;
  }
}

TEST(Scheduler, DdpmLastStepReturnsX0AndClips) {
  Generator gen(4);
  Tensor x0 = uniform({1, 8, 2}, -0.9f, 0.9f, gen);
  Tensor eps = randn({1, 8, 2}, gen);
  DdpmScheduler ddpm;
  Tensor x = ddpm.step(eps, 0, ddpm.add_noise(x0, eps, {0}), Tensor());
  EXPECT_LT(max_abs_diff(x, x0), 1e-5f);
  // With eps^ = 0 and x far outside, x0^ = x / sqrt(acp) clips to +-1 at the last step.
  Tensor big = full({1, 8, 2}, 5.f);
  Tensor y = ddpm.step(zeros({1, 8, 2}), 0, big, Tensor());
  for (float v : y.to_vector()) EXPECT_FLOAT_EQ(v, 1.f);
}

TEST(Scheduler, AddNoiseClosedForm) {
  DdpmScheduler ddpm;
  Tensor x0 = full({2, 3}, 1.f), eps = full({2, 3}, 2.f);
  Tensor y = ddpm.add_noise(x0, eps, {0, 49});
  const auto& acp = ddpm.schedule().alphas_cumprod;
  EXPECT_NEAR(y.at({0, 0}), std::sqrt(acp[0]) + 2 * std::sqrt(1 - acp[0]), 1e-6);
  EXPECT_NEAR(y.at({1, 2}), std::sqrt(acp[49]) + 2 * std::sqrt(1 - acp[49]), 1e-6);
}

TEST(Scheduler, Errors) {
  DdpmScheduler ddpm;
  Tensor x = zeros({2, 3});
  EXPECT_THROW(ddpm.add_noise(x, x, {0}), Error);
  EXPECT_THROW(ddpm.add_noise(x, x, {0, 100}), Error);
  EXPECT_THROW(ddpm.step(x, 100, x, x), Error);
  EXPECT_THROW(ddpm.step(x, 5, x, Tensor()), Error);
  EXPECT_THROW(ddpm.step(zeros({3, 2}), 5, x, x), Error);
  EXPECT_THROW(DdimScheduler(0), Error);
  EXPECT_THROW(DdimScheduler(101), Error);
  try {
    ddpm.step(x, -1, x, x);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("timestep -1"), std::string::npos) << e.what();
  }
}
