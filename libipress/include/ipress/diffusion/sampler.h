#pragma once
// Training windows of Diffusion Policy's SequenceSampler (sequence_length T = horizon,
// pad_before = To - 1, pad_after = Ta - 1 by default): for an episode of L steps, window starts
// s = -(To-1), ..., L - T + pad_after (none if that range is empty), each covering steps
// s .. s+T-1; steps outside the episode are replicate-padded (clamped to 0 or L-1), for every key,
// actions included. Observations use the first To steps of a window, actions all T.
// Defaults: T 16, To 2, Ta 1 (this project's action horizon). With Ta = 1, DP's pad_after = 0
// leaves the last T - To steps of every episode out of every window's observations;
// pad_after = T - To makes every step the newest observation of one window (the quick pipeline's
// choice: bench/RESULTS.md, "Study").
#include <cstddef>
#include <cstdint>
#include <vector>

namespace ipress::diffusion {

struct HorizonOptions {
  int64_t horizon = 16;        // T, predicted actions
  int64_t n_obs_steps = 2;     // To
  int64_t n_action_steps = 1;  // Ta, executed actions
};

struct SequenceWindow {
  int64_t episode = 0;  // index into the episode list given to the sampler
  int64_t start = 0;    // s (may be negative)
};

class SequenceSampler {
 public:
  /// pad_after < 0 means Diffusion Policy's Ta - 1. Throws ipress::Error for non-positive
  /// horizons, To > T, Ta > T - To + 1, pad_after > T - To or a negative length.
  SequenceSampler(const std::vector<int64_t>& episode_lengths, const HorizonOptions& options = {},
                  int64_t pad_after = -1);
  int64_t pad_after() const { return pad_after_; }
  const HorizonOptions& options() const { return options_; }
  size_t size() const { return windows_.size(); }
  /// Bounds checked.
  const SequenceWindow& window(size_t i) const;
  /// Episode step of position k (0 <= k < T) of window i, replicate-padded.
  int64_t step(size_t i, int64_t k) const;
  /// Steps of positions 0..count-1 of window i (count <= T).
  std::vector<int64_t> steps(size_t i, int64_t count) const;

 private:
  HorizonOptions options_;
  int64_t pad_after_ = 0;
  std::vector<int64_t> lengths_;
  std::vector<SequenceWindow> windows_;
};

}  // namespace ipress::diffusion
