#pragma once
// Synthetic EpisodeRecords for the data/ tests: small (8x12 images, 0.2 s pre-roll), every field
// filled from Generator(seed), length depending on the index, so tests do not need the simulator.
#include <cmath>
#include <cstdint>

#include "ipress/base/rng.h"
#include "ipress/data/episode.h"

namespace testing_support {

inline ipress::data::EpisodeRecord synthetic_episode(uint64_t seed, int64_t index) {
  ipress::Generator g(seed);
  ipress::data::EpisodeRecord r;
  r.seed = seed;
  r.button_type = index % 2 ? "arcade_24mm" : "tactile_12mm";
  r.image_height = 8;
  r.image_width = 12;
  const int T = 5 + static_cast<int>(index % 4);
  for (int t = 0; t < T; ++t) {
    r.actions.push_back({float(g.normal(0, 0.01)), float(g.normal(0, 0.01)), float(g.normal(0, 0.01))});
    r.eef_pos.push_back({float(g.uniform()), float(g.uniform()), float(g.uniform())});
    r.button_state.push_back(t >= T - 2 ? 1 : 0);
    for (int i = 0; i < r.image_height * r.image_width * 3; ++i) r.wrist_rgb.push_back(uint8_t(g.uniform_int(256)));
  }
  r.mic_preroll_samples = 9600;
  const int64_t S = r.mic_preroll_samples + T * 4800;
  for (int64_t i = 0; i < S; ++i) r.mic.push_back(float(std::round(g.normal(0, 0.01) * 8388608.0) / 8388608.0));
  for (int i = 0; i < T * 100; ++i) {
    std::array<float, 6> w;
    for (float& v : w) v = float(g.normal());
    r.wrench.push_back(w);
  }
  r.pressed = true;
  r.retracted = index % 3 != 2;
  r.success = r.retracted;
  r.press_step = T - 2;
  r.peak_fz_n = 2.5 + g.uniform();
  return r;
}

inline bool same_episode(const ipress::data::EpisodeRecord& a, const ipress::data::EpisodeRecord& b) {
  return a.seed == b.seed && a.button_type == b.button_type && a.control_rate_hz == b.control_rate_hz &&
         a.image_height == b.image_height && a.image_width == b.image_width && a.actions == b.actions &&
         a.wrist_rgb == b.wrist_rgb && a.button_state == b.button_state && a.eef_pos == b.eef_pos &&
         a.mic_rate_hz == b.mic_rate_hz && a.mic_preroll_samples == b.mic_preroll_samples && a.mic == b.mic &&
         a.ft_rate_hz == b.ft_rate_hz && a.wrench == b.wrench && a.pressed == b.pressed && a.retracted == b.retracted &&
         a.success == b.success && a.protective_stop == b.protective_stop && a.timeout == b.timeout &&
         a.press_step == b.press_step && a.peak_fz_n == b.peak_fz_n && a.button_contact == b.button_contact &&
         a.policy_input == b.policy_input && a.policy_input_dim == b.policy_input_dim &&
         a.policy_input_kind == b.policy_input_kind;
}

}  // namespace testing_support
