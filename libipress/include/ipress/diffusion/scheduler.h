#pragma once
// Noise schedulers of Diffusion Policy (diffusers 0.11.1 semantics, epsilon prediction):
//   schedule squaredcos_cap_v2: alpha_bar(s) = cos^2(((s + 0.008) / 1.008) pi/2),
//     beta_i = min(1 - alpha_bar((i+1)/N) / alpha_bar(i/N), 0.999), alphas_cumprod = prod (1 - beta).
//   add_noise: x_t = sqrt(acp_t) x0 + sqrt(1 - acp_t) eps, one t per batch row.
//   DDPM step (inference steps = train steps, prev = t - 1, acp_prev = 1 at t = 0; fixed_small):
//     x0^ = clip((x - sqrt(1-acp_t) eps^) / sqrt(acp_t), -1, 1)
//     mu = sqrt(acp_prev) beta_t / (1-acp_t) x0^ + sqrt(alpha_t) (1-acp_prev) / (1-acp_t) x
//     x_prev = mu + sigma z for t > 0, sigma^2 = max(1e-20, (1-acp_prev)/(1-acp_t) beta_t).
//   DDIM step (eta 0, set_alpha_to_one): timesteps arange(K) * (N/K) reversed (K=16: 90,...,6,0),
//     prev = t - N/K (acp_prev = 1 if prev < 0), x_prev = sqrt(acp_prev) x0^ + sqrt(1-acp_prev) eps^.
// Schedule constants are computed in double, tensors are float32 of any shape (B, ...). Steps and
// add_noise are not differentiated (they take data, not parameters). Bad t or shapes throw
// ipress::Error naming the scheduler and the values.
#include <cstdint>
#include <vector>

#include "ipress/base/rng.h"
#include "ipress/core/tensor.h"

namespace ipress::diffusion {

/// betas, alphas = 1 - betas and their cumulative product for N train steps (squaredcos_cap_v2).
struct NoiseSchedule {
  std::vector<double> betas, alphas, alphas_cumprod;
  int64_t num_train_timesteps() const { return int64_t(betas.size()); }
};
NoiseSchedule squaredcos_cap_v2(int64_t num_train_timesteps, double max_beta = 0.999);

struct SchedulerOptions {
  int64_t num_train_timesteps = 100;
  bool clip_sample = true;  // clamp x0^ to [-1, 1]
  /// DDIM only (diffusers' step(use_clipped_model_output=...), default false as Diffusion Policy):
  /// re-derive eps^ = (x - sqrt(acp_t) x0^) / sqrt(1 - acp_t) from the clipped x0^ before the step.
  bool use_clipped_model_output = false;
};

/// x0 (B, ...) and noise of the same shape, timesteps B integers in [0, N) -> x_t (B, ...).
Tensor add_noise(const NoiseSchedule& schedule, const Tensor& x0, const Tensor& noise,
                 const std::vector<int64_t>& timesteps);

class DdpmScheduler {
 public:
  explicit DdpmScheduler(const SchedulerOptions& options = {});
  const NoiseSchedule& schedule() const { return schedule_; }
  /// N-1, ..., 0.
  std::vector<int64_t> timesteps() const;
  Tensor add_noise(const Tensor& x0, const Tensor& noise, const std::vector<int64_t>& t) const {
    return diffusion::add_noise(schedule_, x0, noise, t);
  }
  /// One reverse step from x_t with predicted noise eps; z is the step noise (shape of x; used
  /// only for t > 0, may be undefined at t = 0).
  Tensor step(const Tensor& eps, int64_t t, const Tensor& x, const Tensor& z) const;
  /// Same with z ~ N(0, I) drawn from gen (row-major) when t > 0.
  Tensor step(const Tensor& eps, int64_t t, const Tensor& x, Generator& gen) const;

 private:
  SchedulerOptions options_;
  NoiseSchedule schedule_;
};

class DdimScheduler {
 public:
  /// num_inference_steps K in [1, N].
  DdimScheduler(int64_t num_inference_steps, const SchedulerOptions& options = {});
  const NoiseSchedule& schedule() const { return schedule_; }
  int64_t num_inference_steps() const { return k_; }
  /// arange(K) * (N / K), reversed.
  const std::vector<int64_t>& timesteps() const { return timesteps_; }
  Tensor add_noise(const Tensor& x0, const Tensor& noise, const std::vector<int64_t>& t) const {
    return diffusion::add_noise(schedule_, x0, noise, t);
  }
  /// Deterministic (eta 0) step from x_t to x_{t - N/K}.
  Tensor step(const Tensor& eps, int64_t t, const Tensor& x) const;

 private:
  SchedulerOptions options_;
  NoiseSchedule schedule_;
  int64_t k_;
  std::vector<int64_t> timesteps_;
};

}  // namespace ipress::diffusion
