#pragma once
// The generic episode loop: a Policy maps observations to actions on any Cell; run_episode records
// everything into an EpisodeRecord. The expert (sim/expert.h) and the learned policies of `evaluate`
// both run through it.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/cell/cell.h"
#include "ipress/data/episode.h"

namespace ipress::cell {

class Policy {
 public:
  virtual ~Policy() = default;
  /// Called once with the reset observation before the first act().
  virtual void reset(uint64_t seed, const Observation& first) {}
  /// The action (relative EEF-frame displacement [m]) for this observation.
  virtual std::array<double, 3> act(const Observation& obs) = 0;
  /// True when the policy has nothing more to do (the episode then ends before the next act()).
  virtual bool finished() const { return false; }
  /// The low-dimensional input the latest act() gave the learned model besides the image (its
  /// size the same at every step), and its name; empty for policies without one. run_episode
  /// records it per step (EpisodeRecord::policy_input).
  virtual std::vector<float> last_input() const { return {}; }
  virtual std::string input_kind() const { return {}; }
};

struct RolloutConfig {
  double time_limit_s = 30.0;      // episode ends (timeout unless successful) after this
  double retract_height_m = 0.02;  // "retracted" = TCP this far above the cap top after the press
  bool end_when_retracted = false; // stop as soon as pressed && retracted (for learned policies)
};

/// Resets the cell at start_pos with seed, runs the policy until it finishes, a protective stop, or
/// the time limit, and returns the record (every field of EpisodeRecord filled; T = number of
/// actions; the wrench and mic streams cover exactly the T control periods, the mic after its
/// pre-roll). button_type is copied into the record.
data::EpisodeRecord run_episode(Cell& cell, Policy& policy, const std::array<double, 3>& start_pos,
                          uint64_t seed, const RolloutConfig& config, const std::string& button_type);

}  // namespace ipress::cell
