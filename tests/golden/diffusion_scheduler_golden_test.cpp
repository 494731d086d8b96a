// DDPM / DDIM steps against scripts/golden/diffusion.py, which writes out diffusers 0.11.1's step
// formulas with float32 schedule tensors as diffusers keeps them (ours are double, so the
// schedule agrees to float32 rounding: rtol 1e-5; steps: |ours - ref| <= 1e-5 + 1e-4 |ref|).
#include <gtest/gtest.h>

#include "ipress/diffusion/scheduler.h"
#include "support/golden.h"

using namespace ipress;
using namespace ipress::diffusion;
using golden::all_close;
using golden::tensor;

TEST(GoldenScheduler, ScheduleAndSteps) {
  const auto f = golden::load_fixture("diffusion_scheduler.safetensors");
  DdpmScheduler ddpm;
  const auto& s = ddpm.schedule();
  std::vector<float> betas(s.betas.begin(), s.betas.end()), acp(s.alphas_cumprod.begin(), s.alphas_cumprod.end());
  EXPECT_TRUE(all_close(from_vector(betas), tensor(f, "betas"), 1e-5, 1e-9));
  EXPECT_TRUE(all_close(from_vector(acp), tensor(f, "alphas_cumprod"), 1e-5, 1e-12));

  const Tensor x = tensor(f, "x"), eps = tensor(f, "eps"), noise = tensor(f, "noise");
  for (int t : {99, 50, 0})
    EXPECT_TRUE(all_close(ddpm.step(eps, t, x, noise), tensor(f, "ddpm.t" + std::to_string(t)), 1e-4, 1e-5))
        << "ddpm t=" << t;

  DdimScheduler ddim(16);
  EXPECT_EQ(ddim.timesteps(), f.get_i64("ddim.timesteps_k16"));
  for (int t : {90, 42, 0})
    EXPECT_TRUE(all_close(ddim.step(eps, t, x), tensor(f, "ddim.k16.t" + std::to_string(t)), 1e-4, 1e-5))
        << "ddim t=" << t;

  EXPECT_TRUE(all_close(ddpm.add_noise(x, noise, f.get_i64("add_noise.t")), tensor(f, "add_noise.y"), 1e-5, 1e-6));
}
