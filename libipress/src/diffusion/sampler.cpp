#include "ipress/diffusion/sampler.h"

#include <algorithm>
#include <string>

#include "ipress/base/error.h"

namespace ipress::diffusion {

SequenceSampler::SequenceSampler(const std::vector<int64_t>& lengths, const HorizonOptions& o, int64_t pad_after)
    : options_(o), pad_after_(pad_after < 0 ? o.n_action_steps - 1 : pad_after), lengths_(lengths) {
  if (o.horizon <= 0 || o.n_obs_steps <= 0 || o.n_action_steps <= 0 || o.n_obs_steps > o.horizon ||
      o.n_action_steps > o.horizon - o.n_obs_steps + 1)
    throw Error("SequenceSampler: need 0 < To <= T and 0 < Ta <= T - To + 1, got T " + std::to_string(o.horizon) +
                ", To " + std::to_string(o.n_obs_steps) + ", Ta " + std::to_string(o.n_action_steps));
  if (pad_after_ > o.horizon - o.n_obs_steps)
    throw Error("SequenceSampler: pad_after must be <= T - To = " + std::to_string(o.horizon - o.n_obs_steps) +
                " (beyond that a window's observations lie past the episode's end), got " + std::to_string(pad_after_));
  for (size_t e = 0; e < lengths.size(); ++e) {
    const int64_t L = lengths[e];
    if (L < 0) throw Error("SequenceSampler: episode " + std::to_string(e) + " has negative length");
    if (L == 0) continue;
    const int64_t first = -(o.n_obs_steps - 1), last = L - o.horizon + pad_after_;
    for (int64_t s = first; s <= last; ++s) windows_.push_back({int64_t(e), s});
  }
}

const SequenceWindow& SequenceSampler::window(size_t i) const {
  if (i >= windows_.size())
    throw Error("SequenceSampler: window " + std::to_string(i) + " of " + std::to_string(windows_.size()));
  return windows_[i];
}

int64_t SequenceSampler::step(size_t i, int64_t k) const {
  const SequenceWindow& w = window(i);
  if (k < 0 || k >= options_.horizon)
    throw Error("SequenceSampler: position " + std::to_string(k) + " outside the horizon " +
                std::to_string(options_.horizon));
  return std::min(std::max<int64_t>(w.start + k, 0), lengths_[w.episode] - 1);
}

std::vector<int64_t> SequenceSampler::steps(size_t i, int64_t count) const {
  std::vector<int64_t> out;
  for (int64_t k = 0; k < count; ++k) out.push_back(step(i, k));
  return out;
}

}  // namespace ipress::diffusion
