#pragma once
// The automated expert of the demonstrations: start uniformly in a box above the button, a smooth
// randomised approach (quadratic Bezier through a random via-point, minimum-jerk timing) to a point
// a few millimetres above the cap, a slow final descent, retraction (at a speed drawn per episode)
// as soon as the instrumented button_state reads 1 at a control tick, then a hold above the button.
// Actions are relative EEF displacements at the control rate, clipped to max_step_m.
#include <array>
#include <cstdint>
#include <string>

#include "ipress/base/rng.h"
#include "ipress/cell/rollout.h"
#include "ipress/data/episode.h"
#include "ipress/sim/cell_config.h"

namespace ipress::sim {

class SimCell;

struct ExpertConfig {
  // start box, relative to the cap top at rest
  double start_half_xy_m = 0.04;
  double start_min_height_m = 0.04;
  double start_max_height_m = 0.10;
  // approach
  double approach_speed_min_mps = 0.02;  // mean speed along the path, drawn per episode
  double approach_speed_max_mps = 0.04;
  double via_lateral_m = 0.02;           // via-point offset drawn uniformly in +-this (x and y)
  double aim_error_m = 0.001;            // xy aiming error at the button, uniform +-this
  // slow final descent from this height above the cap top, at this speed (both drawn per episode)
  double descent_start_min_m = 0.004;
  double descent_start_max_m = 0.008;
  double descent_speed_min_mps = 0.004;
  double descent_speed_max_mps = 0.008;
  // retract and hold
  double retract_height_m = 0.03;  // above the cap top
  // retraction speed, drawn per episode: a fixed speed puts the same motor sound after every press,
  // a cue a click detector learns instead of the click (bench/RESULTS.md, "Click detector"). The
  // slowest retraction and the hold end within the button's 3-s report hold.
  double retract_speed_min_mps = 0.02;
  double retract_speed_max_mps = 0.06;
  double hold_s = 1.0;
  double max_step_m = 0.01;  // per control tick
  cell::RolloutConfig rollout;     // time limit and the success criterion's retract height
};

/// Throws ipress::Error naming the first invalid parameter.
void validate_expert_config(const ExpertConfig& config);
/// All expert parameters as a JSON object (keys = field names; "rollout" nested).
std::string expert_config_json(const ExpertConfig& config);

/// A start position drawn uniformly from the box above button_top.
std::array<double, 3> sample_start_pos(const ExpertConfig& config, const std::array<double, 3>& button_top,
                                       Generator& g);

class ExpertPolicy : public cell::Policy {
 public:
  ExpertPolicy(const ExpertConfig& config, const std::array<double, 3>& button_top, double control_rate_hz);
  void reset(uint64_t seed, const cell::Observation& first) override;
  std::array<double, 3> act(const cell::Observation& obs) override;
  bool finished() const override;

 private:
  enum class Phase { Approach, Descend, Retract, Hold, Done };
  std::array<double, 3> planned(double t_s) const;
  ExpertConfig cfg_;
  std::array<double, 3> top_;
  double dt_;
  Phase phase_ = Phase::Approach;
  std::array<double, 3> p0_{}, via_{}, p2_{};  // Bezier control points
  double approach_s_ = 1.0, descent_mps_ = 0.006, retract_mps_ = 0.03;
  int tick_ = 0, hold_ticks_ = 0;
};

/// One demonstration in a fresh SimCell: start pose and all randomness from seed.
data::EpisodeRecord run_expert_episode(const CellConfig& cell, const ExpertConfig& expert, uint64_t seed);
/// The same on an existing cell (reuses its renderer; use one cell per thread).
data::EpisodeRecord run_expert_episode(SimCell& cell, const ExpertConfig& expert, uint64_t seed);

}  // namespace ipress::sim
