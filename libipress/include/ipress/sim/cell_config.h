#pragma once
// Every parameter of the simulated cell (sim/sim_cell.h), with the defaults of the reference cell.
// Frames: the cell frame has z up, the panel surface at z = 0 and the button centred at button_xy_m.
// The end-effector (EEF) frame keeps the cell frame's orientation (fixed orientation, tool pointing
// down), its origin is the TCP = the undeflected fingertip point. Units: SI (m, N, s, kg).
#include <array>
#include <string>

#include "ipress/audio/microphone.h"

namespace ipress::sim {

struct CellConfig {
  std::string button_type = "tactile_12mm";  // datasets/buttons/<name>.json
  std::array<double, 2> button_xy_m = {0.0, 0.0};
  // per-episode variation of the button's forces (dome tolerance, wear, temperature): all force
  // knots of the curve are scaled by 1 + jitter * N(0,1), clamped to [0.8, 1.2]
  double button_force_jitter = 0.04;

  // physics and control
  double timestep_s = 0.001;      // 1 kHz physics
  double control_rate_hz = 10.0;  // actions and observations
  double max_step_m = 0.02;       // actions longer than this are scaled down to it (per tick)
  // instrumented button: the microcontroller samples the switch at the physics rate and reports a
  // press until this long after the contact last closed (a pulse stretcher). With immediate
  // retraction the contact is closed for one 10 Hz tick only; held for the 3-s audio window, the
  // reported state says "a press is in the window the microphone heard". 0 = the raw contact.
  double button_report_hold_s = 3.0;

  // robot: 3 Cartesian slide axes with stiff position servos, gravity compensated
  double robot_stiffness_n_per_m = 20000;
  double robot_mass_kg = 1.0;
  double robot_damping_ns_per_m = 280;  // ~critical for the defaults

  // compliant fingertip (slide along the tool axis between the F/T sensor and the contact geom)
  double fingertip_stiffness_n_per_m = 3000;
  double fingertip_damping_ns_per_m = 3.0;
  double fingertip_mass_kg = 0.02;
  double fingertip_radius_m = 0.009;   // rubber-tipped finger, about a human fingertip
  double fingertip_length_m = 0.07;    // tip point to the F/T sensor
  double fingertip_max_compression_m = 0.012;

  // F/T sensor (tared at reset; then a per-episode bias and white noise are added)
  double ft_force_noise_n = 0.02;
  double ft_torque_noise_nm = 0.0005;
  double ft_force_bias_n = 0.1;  // standard deviation of the per-episode bias per axis
  double ft_torque_bias_nm = 0.002;
  double protective_stop_force_n = 30.0;  // |F| above this stops the robot and ends the episode

  // wrist camera
  int image_height = 240;
  int image_width = 320;
  bool render = true;             // false: images are all zero (physics-only runs)
  bool randomize_visuals = true;  // per-episode light, colours and panel texture
  bool render_shadows = true;     // shadow of the key light (an extra pass per frame)
  int render_msaa_samples = 0;    // multisample anti-aliasing (0 = off; 4 costs ~2x per frame)
  double camera_fovy_deg = 58.0;
  // Mounted 50 mm behind the tool axis: the fingertip hides the cap at contact, while during the
  // approach the cap is in view in ~94 % of the expert's frames (at 32 mm the finger hid it in ~40 %:
  // a button ahead of the tool sat behind the finger for whole stretches of the approach).
  std::array<double, 3> camera_pos_m = {0.0, -0.05, 0.07};      // in the EEF frame
  std::array<double, 3> camera_target_m = {0.0, 0.005, -0.04};  // point it looks at, EEF frame

  // microphone
  bool synthesize_audio = true;  // false: mic streams are silent (all zero)
  double mic_preroll_s = 3.0;    // idle audio before step 0 (>= 3 s: the first 3-s window is full)
  audio::MicrophoneConfig mic;
};

/// Throws ipress::Error naming the first invalid parameter.
void validate_cell_config(const CellConfig& config);
/// All parameters as a JSON object (for the dataset's /data attrs), keys = field names, plus
/// "button": the button type's parameters as read from its file (ipress::Error if unknown).
std::string cell_config_json(const CellConfig& config);
/// The wrist camera's size as "240x320" (height x width), and back; parse_image_size throws a
/// std::string saying what is wrong (base/option_table.h parse functions).
std::string image_size_text(int height, int width);
void parse_image_size(const std::string& text, int& height, int& width);

}  // namespace ipress::sim
