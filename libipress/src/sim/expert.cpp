#include "ipress/sim/expert.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "ipress/base/error.h"
#include "ipress/sim/sim_cell.h"

namespace ipress::sim {
namespace {

std::array<double, 3> clip(std::array<double, 3> a, double max_norm) {
  const double n = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
  if (n > max_norm)
    for (double& v : a) v *= max_norm / n;
  return a;
}

double min_jerk(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
}

}  // namespace

void validate_expert_config(const ExpertConfig& c) {
  auto require = [](bool ok, const char* what) {
    if (!ok) throw Error(std::string("expert config: ") + what);
  };
  require(c.start_half_xy_m >= 0, "start_half_xy_m must be >= 0");
  require(c.start_min_height_m > c.descent_start_max_m && c.start_max_height_m >= c.start_min_height_m,
          "need descent_start_max_m < start_min_height_m <= start_max_height_m");
  require(c.approach_speed_min_mps > 0 && c.approach_speed_max_mps >= c.approach_speed_min_mps,
          "approach speeds must be 0 < min <= max");
  require(c.descent_start_min_m > 0 && c.descent_start_max_m >= c.descent_start_min_m,
          "descent start heights must be 0 < min <= max");
  require(c.descent_speed_min_mps > 0 && c.descent_speed_max_mps >= c.descent_speed_min_mps,
          "descent speeds must be 0 < min <= max");
  require(c.via_lateral_m >= 0 && c.aim_error_m >= 0, "via_lateral_m and aim_error_m must be >= 0");
  require(c.retract_height_m > c.rollout.retract_height_m,
          "retract_height_m must exceed rollout.retract_height_m (the success criterion)");
  require(c.retract_speed_min_mps > 0 && c.retract_speed_max_mps >= c.retract_speed_min_mps,
          "retraction speeds must be 0 < min <= max");
  require(c.hold_s >= 0 && c.max_step_m > 0, "max_step_m must be > 0 and hold_s >= 0");
}

std::string expert_config_json(const ExpertConfig& c) {
  nlohmann::ordered_json j;
  j["start_half_xy_m"] = c.start_half_xy_m;
  j["start_min_height_m"] = c.start_min_height_m;
  j["start_max_height_m"] = c.start_max_height_m;
  j["approach_speed_min_mps"] = c.approach_speed_min_mps;
  j["approach_speed_max_mps"] = c.approach_speed_max_mps;
  j["via_lateral_m"] = c.via_lateral_m;
  j["aim_error_m"] = c.aim_error_m;
  j["descent_start_min_m"] = c.descent_start_min_m;
  j["descent_start_max_m"] = c.descent_start_max_m;
  j["descent_speed_min_mps"] = c.descent_speed_min_mps;
  j["descent_speed_max_mps"] = c.descent_speed_max_mps;
  j["retract_height_m"] = c.retract_height_m;
  j["retract_speed_min_mps"] = c.retract_speed_min_mps;
  j["retract_speed_max_mps"] = c.retract_speed_max_mps;
  j["hold_s"] = c.hold_s;
  j["max_step_m"] = c.max_step_m;
  j["rollout"] = {{"time_limit_s", c.rollout.time_limit_s},
                  {"retract_height_m", c.rollout.retract_height_m},
                  {"end_when_retracted", c.rollout.end_when_retracted}};
  return j.dump();
}

std::array<double, 3> sample_start_pos(const ExpertConfig& c, const std::array<double, 3>& top, Generator& g) {
  return {top[0] + g.uniform(-c.start_half_xy_m, c.start_half_xy_m),
          top[1] + g.uniform(-c.start_half_xy_m, c.start_half_xy_m),
          top[2] + g.uniform(c.start_min_height_m, c.start_max_height_m)};
}

ExpertPolicy::ExpertPolicy(const ExpertConfig& config, const std::array<double, 3>& button_top,
                           double control_rate_hz)
    : cfg_(config), top_(button_top), dt_(1.0 / control_rate_hz) {
  validate_expert_config(cfg_);
}

void ExpertPolicy::reset(uint64_t seed, const cell::Observation& first) {
  Generator g = Generator::derive(seed, 201);
  phase_ = Phase::Approach;
  tick_ = 0;
  hold_ticks_ = 0;
  p0_ = first.eef_pos;
  const double descent_start = g.uniform(cfg_.descent_start_min_m, cfg_.descent_start_max_m);
  p2_ = {top_[0] + g.uniform(-cfg_.aim_error_m, cfg_.aim_error_m),
         top_[1] + g.uniform(-cfg_.aim_error_m, cfg_.aim_error_m), top_[2] + descent_start};
  const double u = g.uniform(0.3, 0.7);
  via_ = {p0_[0] + u * (p2_[0] - p0_[0]) + g.uniform(-cfg_.via_lateral_m, cfg_.via_lateral_m),
          p0_[1] + u * (p2_[1] - p0_[1]) + g.uniform(-cfg_.via_lateral_m, cfg_.via_lateral_m),
          std::max(p0_[2] + u * (p2_[2] - p0_[2]), p2_[2] + 0.01)};
  // path length of the Bezier (polyline estimate) / mean speed, at least 0.5 s
  double length = 0;
  std::array<double, 3> prev = p0_;
  for (int i = 1; i <= 32; ++i) {
    const double s = i / 32.0;
    std::array<double, 3> q;
    for (int k = 0; k < 3; ++k)
      q[k] = (1 - s) * (1 - s) * p0_[k] + 2 * (1 - s) * s * via_[k] + s * s * p2_[k];
    length += std::sqrt((q[0] - prev[0]) * (q[0] - prev[0]) + (q[1] - prev[1]) * (q[1] - prev[1]) +
                        (q[2] - prev[2]) * (q[2] - prev[2]));
    prev = q;
  }
  const double speed = g.uniform(cfg_.approach_speed_min_mps, cfg_.approach_speed_max_mps);
  approach_s_ = std::max(0.5, length / speed);
  descent_mps_ = g.uniform(cfg_.descent_speed_min_mps, cfg_.descent_speed_max_mps);
  // drawn last, so the draws above (and with them every approach) do not depend on it
  retract_mps_ = g.uniform(cfg_.retract_speed_min_mps, cfg_.retract_speed_max_mps);
}

std::array<double, 3> ExpertPolicy::planned(double t_s) const {
  const double s = min_jerk(t_s / approach_s_);
  std::array<double, 3> q;
  for (int k = 0; k < 3; ++k) q[k] = (1 - s) * (1 - s) * p0_[k] + 2 * (1 - s) * s * via_[k] + s * s * p2_[k];
  return q;
}

std::array<double, 3> ExpertPolicy::act(const cell::Observation& obs) {
  const std::array<double, 3>& p = obs.eef_pos;
  std::array<double, 3> a = {0, 0, 0};
  if ((phase_ == Phase::Approach || phase_ == Phase::Descend) && obs.button_state) phase_ = Phase::Retract;
  if (phase_ == Phase::Approach && (tick_ + 1) * dt_ >= approach_s_) phase_ = Phase::Descend;
  switch (phase_) {
    case Phase::Approach: {
      const auto q = planned((tick_ + 1) * dt_);
      a = {q[0] - p[0], q[1] - p[1], q[2] - p[2]};
      break;
    }
    case Phase::Descend:
      a = {p2_[0] - p[0], p2_[1] - p[1], -descent_mps_ * dt_};
      break;
    case Phase::Retract: {
      const double goal_z = top_[2] + cfg_.retract_height_m;
      const double dz = goal_z - p[2];
      a = clip({p2_[0] - p[0], p2_[1] - p[1], dz}, retract_mps_ * dt_);
      if (dz <= retract_mps_ * dt_) phase_ = Phase::Hold;
      break;
    }
    case Phase::Hold:
      if (++hold_ticks_ >= static_cast<int>(std::lround(cfg_.hold_s / dt_))) phase_ = Phase::Done;
      break;
    case Phase::Done:
      break;
  }
  ++tick_;
  return clip(a, cfg_.max_step_m);
}

bool ExpertPolicy::finished() const { return phase_ == Phase::Done; }

data::EpisodeRecord run_expert_episode(SimCell& cell, const ExpertConfig& expert, uint64_t seed) {
  validate_expert_config(expert);
  Generator g = Generator::derive(seed, 200);
  const auto top = cell.button_top_pos();
  const auto start = sample_start_pos(expert, top, g);
  ExpertPolicy policy(expert, top, cell.control_rate_hz());
  return cell::run_episode(cell, policy, start, seed, expert.rollout, cell.config().button_type);
}

data::EpisodeRecord run_expert_episode(const CellConfig& cell_config, const ExpertConfig& expert, uint64_t seed) {
  SimCell cell(cell_config);
  return run_expert_episode(cell, expert, seed);
}

}  // namespace ipress::sim
