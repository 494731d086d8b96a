#include "ipress/cell/rollout.h"

#include <algorithm>
#include <cmath>

#include "ipress/base/error.h"

namespace ipress::cell {

data::EpisodeRecord run_episode(Cell& cell, Policy& policy, const std::array<double, 3>& start_pos,
                          uint64_t seed, const RolloutConfig& config, const std::string& button_type) {
  if (!(config.time_limit_s > 0)) throw Error("run_episode: time_limit_s must be > 0");
  data::EpisodeRecord rec;
  rec.seed = seed;
  rec.button_type = button_type;
  rec.control_rate_hz = cell.control_rate_hz();
  rec.mic_rate_hz = cell.mic_rate_hz();
  rec.ft_rate_hz = cell.ft_rate_hz();
  const double top_z = cell.button_top_pos()[2];
  const int max_steps = static_cast<int>(std::lround(config.time_limit_s * cell.control_rate_hz()));

  Observation obs = cell.reset(seed, start_pos);
  rec.image_height = obs.image_height;
  rec.image_width = obs.image_width;
  rec.mic_preroll_samples = static_cast<int64_t>(obs.mic.size());
  rec.mic = obs.mic;  // a copy: the policy hears the pre-roll too (its live AST's first windows)
  policy.reset(seed, obs);

  const size_t frame = static_cast<size_t>(obs.image_height) * obs.image_width * 3;
  // Room for the whole episode up front: growing the image stream by reallocation copies tens of
  // MB at a doubling, which on a real cell stalls the 10-Hz loop past its tick (bench/RESULTS.md,
  // "Real cell"); the reservation is only committed as frames are written.
  rec.wrist_rgb.reserve(frame * static_cast<size_t>(max_steps));
  rec.mic.reserve(rec.mic.size() + static_cast<size_t>(std::llround(config.time_limit_s * cell.mic_rate_hz())));
  rec.peak_fz_n = 0.0;
  int t = 0;
  for (; t < max_steps; ++t) {
    if (policy.finished()) break;
    if (config.end_when_retracted && rec.pressed && rec.retracted) break;
    const std::array<double, 3> a = policy.act(obs);
    rec.actions.push_back({static_cast<float>(a[0]), static_cast<float>(a[1]), static_cast<float>(a[2])});
    const std::vector<float> input = policy.last_input();
    if (t == 0) {
      rec.policy_input_dim = static_cast<int64_t>(input.size());
      rec.policy_input_kind = input.empty() ? std::string() : policy.input_kind();
    } else if (static_cast<int64_t>(input.size()) != rec.policy_input_dim) {
      throw Error("run_episode: the policy's input changed size from " + std::to_string(rec.policy_input_dim) +
                  " to " + std::to_string(input.size()) + " values at step " + std::to_string(t));
    }
    rec.policy_input.insert(rec.policy_input.end(), input.begin(), input.end());
    if (obs.rgb.size() != frame) throw Error("run_episode: the cell returned an image of the wrong size");
    rec.wrist_rgb.insert(rec.wrist_rgb.end(), obs.rgb.begin(), obs.rgb.end());
    rec.button_state.push_back(obs.button_state);
    rec.button_contact.push_back(obs.button_contact);
    rec.eef_pos.push_back({static_cast<float>(obs.eef_pos[0]), static_cast<float>(obs.eef_pos[1]),
                           static_cast<float>(obs.eef_pos[2])});
    if (obs.button_state && !rec.pressed) {
      rec.pressed = true;
      rec.press_step = t;
    }

    obs = cell.step(a);
    rec.wrench.insert(rec.wrench.end(), obs.wrench.begin(), obs.wrench.end());
    rec.mic.insert(rec.mic.end(), obs.mic.begin(), obs.mic.end());
    rec.peak_fz_n = std::max(rec.peak_fz_n, obs.peak_fz_n);
    // a press seen by the instrumentation after the last action also counts
    if (obs.button_state && !rec.pressed) {
      rec.pressed = true;
      rec.press_step = t + 1;
    }
    if (rec.pressed && obs.eef_pos[2] > top_z + config.retract_height_m) rec.retracted = true;
    if (obs.protective_stop) {
      rec.protective_stop = true;
      ++t;
      break;
    }
  }
  rec.timeout = !rec.protective_stop && t >= max_steps && !policy.finished() && !(rec.pressed && rec.retracted);
  rec.success = rec.pressed && rec.retracted && !rec.protective_stop && !rec.timeout;
  return rec;
}

}  // namespace ipress::cell
