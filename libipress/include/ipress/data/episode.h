#pragma once
// One recorded episode of the cell: what `collect` writes as /data/demo_<i> and `evaluate` as
// /data/rollout_<i> (layout in datasets/SCHEMA.md). Produced by the simulator (sim/), consumed
// by the dataset writer (data/). All arrays are row-major and time-major.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace ipress::data {

struct EpisodeRecord {
  // --- identity ---
  uint64_t seed = 0;                 // the episode's own seed (derived from the run seed + index)
  std::string button_type;           // name of the button type file (datasets/buttons/<name>.json)

  // --- control-rate streams: T steps at control_rate_hz (10 Hz) ---
  double control_rate_hz = 10.0;
  int image_height = 240;
  int image_width = 320;
  std::vector<std::array<float, 3>> actions;  // (T,3) relative displacement in the EEF frame [m]
  std::vector<uint8_t> wrist_rgb;             // (T,H,W,3) RGB, row 0 = top of the image
  std::vector<uint8_t> button_state;          // (T,) instrumented (reported) state at each tick
  std::vector<uint8_t> button_contact;        // (T,) the switch itself at each tick (optional: empty
                                              // in records made without it)
  std::vector<std::array<float, 3>> eef_pos;  // (T,3) fingertip position in the cell frame [m]
  // What a learned policy received besides the image at step t (rollouts of `evaluate` only; empty
  // for demonstrations and for policies with no such input): (T, policy_input_dim), row-major.
  // policy_input_kind names it: "button_state" (oracle), "predicted_state" (soft-sensor: the click
  // detector's 0/1 decision on the live mic), "logits" or "embedding" (the AST-feature strategies).
  std::vector<float> policy_input;
  int64_t policy_input_dim = 0;
  std::string policy_input_kind;

  // --- microphone: mono 48 kHz in [-1,1), 24-bit quantised ---
  double mic_rate_hz = 48000.0;
  int64_t mic_preroll_samples = 0;  // samples recorded before step 0 (>= 3 s), so that the
                                    // 3-s window ending at step t is mic[preroll + t*hop - 3s*rate,
                                    // preroll + t*hop)
  std::vector<float> mic;

  // --- F/T sensor at the wrist, in the sensor frame (z up) ---
  double ft_rate_hz = 1000.0;
  std::vector<std::array<float, 6>> wrench;  // (S_ft,6) Fx,Fy,Fz [N], Tx,Ty,Tz [N m]

  // --- outcome ---
  bool pressed = false;            // instrumented button reported a press during the episode
  bool retracted = false;          // after the press, the fingertip rose above the retract height
  bool success = false;            // pressed && retracted && !protective_stop && !timeout
  bool protective_stop = false;    // |F| exceeded the force limit
  bool timeout = false;
  int press_step = -1;             // first control step at which button_state == 1
  double peak_fz_n = 0.0;          // max contact force along the press axis [N] (bias removed)
};

}  // namespace ipress::data
