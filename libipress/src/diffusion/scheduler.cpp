#include "ipress/diffusion/scheduler.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "ipress/base/error.h"

namespace ipress::diffusion {
namespace {

constexpr double kPi = 3.14159265358979323846;

void check_t(const NoiseSchedule& s, int64_t t, const char* who) {
  if (t < 0 || t >= s.num_train_timesteps())
    throw Error(std::string(who) + ": timestep " + std::to_string(t) + " outside [0, " +
                std::to_string(s.num_train_timesteps()) + ")");
}

void check_same(const Tensor& a, const Tensor& b, const char* who, const char* na, const char* nb) {
  if (!a.defined() || !b.defined() || a.shape() != b.shape())
    throw Error(std::string(who) + ": " + na + " " + shape_str(a) + " and " + nb + " " + shape_str(b) +
                " must be defined and of equal shape");
}

// x0^ = clip((x - sqrt(1 - acp) eps) / sqrt(acp)) and the combination a * x0^ + b * x + c * eps
// (+ d * z), element-wise.
Tensor combine(const Tensor& eps, const Tensor& x, double acp_t, bool clip, double a, double b, double c,
               const Tensor* z, double d) {
  Tensor out = empty(x.shape());
  const float* pe = eps.data();
  const float* px = x.data();
  const float* pz = z ? z->data() : nullptr;
  float* po = out.data();
  const double sb = std::sqrt(1.0 - acp_t), sa = std::sqrt(acp_t);
  for (int64_t i = 0; i < x.numel(); ++i) {
    double x0 = (double(px[i]) - sb * double(pe[i])) / sa;
    if (clip) x0 = std::min(1.0, std::max(-1.0, x0));
    double v = a * x0 + b * double(px[i]) + c * double(pe[i]);
    if (pz) v += d * double(pz[i]);
    po[i] = float(v);
  }
  return out;
}

}  // namespace

NoiseSchedule squaredcos_cap_v2(int64_t n, double max_beta) {
  if (n <= 0) throw Error("squaredcos_cap_v2: num_train_timesteps must be positive, got " + std::to_string(n));
  auto alpha_bar = [](double s) {
    const double c = std::cos((s + 0.008) / 1.008 * kPi / 2);
    return c * c;
  };
  NoiseSchedule s;
  double prod = 1.0;
  for (int64_t i = 0; i < n; ++i) {
    const double beta = std::min(1.0 - alpha_bar(double(i + 1) / double(n)) / alpha_bar(double(i) / double(n)), max_beta);
    s.betas.push_back(beta);
    s.alphas.push_back(1.0 - beta);
    prod *= 1.0 - beta;
    s.alphas_cumprod.push_back(prod);
  }
  return s;
}

Tensor add_noise(const NoiseSchedule& s, const Tensor& x0, const Tensor& noise, const std::vector<int64_t>& t) {
  check_same(x0, noise, "add_noise", "x0", "noise");
  if (x0.ndim() < 1 || int64_t(t.size()) != x0.dim(0))
    throw Error("add_noise: " + std::to_string(t.size()) + " timesteps for x0 " + shape_str(x0) +
                " (need one per row)");
  Tensor out = empty(x0.shape());
  const int64_t row = x0.numel() / x0.dim(0);
  const float* a = x0.data();
  const float* n = noise.data();
  float* o = out.data();
  for (int64_t b = 0; b < x0.dim(0); ++b) {
    check_t(s, t[b], "add_noise");
    const double acp = s.alphas_cumprod[t[b]];
    const double sa = std::sqrt(acp), sb = std::sqrt(1.0 - acp);
    for (int64_t i = b * row; i < (b + 1) * row; ++i) o[i] = float(sa * a[i] + sb * n[i]);
  }
  return out;
}

DdpmScheduler::DdpmScheduler(const SchedulerOptions& options)
    : options_(options), schedule_(squaredcos_cap_v2(options.num_train_timesteps)) {}

std::vector<int64_t> DdpmScheduler::timesteps() const {
  std::vector<int64_t> ts;
  for (int64_t t = schedule_.num_train_timesteps() - 1; t >= 0; --t) ts.push_back(t);
  return ts;
}

Tensor DdpmScheduler::step(const Tensor& eps, int64_t t, const Tensor& x, const Tensor& z) const {
  check_t(schedule_, t, "DdpmScheduler::step");
  check_same(eps, x, "DdpmScheduler::step", "eps", "x");
  if (t > 0) check_same(z, x, "DdpmScheduler::step", "noise", "x");
  const double acp_t = schedule_.alphas_cumprod[t];
  const double acp_prev = t > 0 ? schedule_.alphas_cumprod[t - 1] : 1.0;
  const double beta_t = schedule_.betas[t], alpha_t = schedule_.alphas[t];
  const double c0 = std::sqrt(acp_prev) * beta_t / (1.0 - acp_t);
  const double ct = std::sqrt(alpha_t) * (1.0 - acp_prev) / (1.0 - acp_t);
  const double var = std::max(1e-20, (1.0 - acp_prev) / (1.0 - acp_t) * beta_t);
  return combine(eps, x, acp_t, options_.clip_sample, c0, ct, 0.0, t > 0 ? &z : nullptr, std::sqrt(var));
}

Tensor DdpmScheduler::step(const Tensor& eps, int64_t t, const Tensor& x, Generator& gen) const {
  Tensor z;
  if (t > 0) z = randn(x.shape(), gen);
  return step(eps, t, x, z);
}

DdimScheduler::DdimScheduler(int64_t k, const SchedulerOptions& options)
    : options_(options), schedule_(squaredcos_cap_v2(options.num_train_timesteps)), k_(k) {
  const int64_t n = schedule_.num_train_timesteps();
  if (k < 1 || k > n)
    throw Error("DdimScheduler: num_inference_steps " + std::to_string(k) + " outside [1, " + std::to_string(n) + "]");
  for (int64_t i = k - 1; i >= 0; --i) timesteps_.push_back(i * (n / k));
}

Tensor DdimScheduler::step(const Tensor& eps, int64_t t, const Tensor& x) const {
  check_t(schedule_, t, "DdimScheduler::step");
  check_same(eps, x, "DdimScheduler::step", "eps", "x");
  const int64_t prev = t - schedule_.num_train_timesteps() / k_;
  const double acp_t = schedule_.alphas_cumprod[t];
  const double acp_prev = prev >= 0 ? schedule_.alphas_cumprod[prev] : 1.0;
  if (options_.use_clipped_model_output && options_.clip_sample) {
    // x_prev = sqrt(acp_prev) x0^ + sqrt(1 - acp_prev) (x - sqrt(acp_t) x0^) / sqrt(1 - acp_t)
    const double r = std::sqrt(1.0 - acp_prev) / std::sqrt(1.0 - acp_t);
    return combine(eps, x, acp_t, true, std::sqrt(acp_prev) - r * std::sqrt(acp_t), r, 0.0, nullptr, 0.0);
  }
  return combine(eps, x, acp_t, options_.clip_sample, std::sqrt(acp_prev), 0.0, std::sqrt(1.0 - acp_prev),
                 nullptr, 0.0);
}

}  // namespace ipress::diffusion
