#include "ipress/sim/cell_config.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <regex>

#include "ipress/base/error.h"
#include "ipress/sim/button.h"

namespace ipress::sim {
namespace {

void require(bool ok, const char* name, const char* what) {
  if (!ok) throw Error(std::string("cell config: ") + name + " " + what);
}

}  // namespace

void validate_cell_config(const CellConfig& c) {
  require(!c.button_type.empty(), "button_type", "is empty");
  require(c.timestep_s > 0 && c.timestep_s <= 0.002, "timestep_s", "must be in (0, 0.002] (>= 500 Hz)");
  require(c.control_rate_hz > 0 && c.control_rate_hz * c.timestep_s <= 0.5, "control_rate_hz",
          "must be positive and at most half the physics rate");
  const double ratio = 1.0 / (c.control_rate_hz * c.timestep_s);
  require(std::abs(ratio - std::round(ratio)) < 1e-6, "control_rate_hz",
          "must divide the physics rate (1/timestep_s) into a whole number of steps");
  require(c.max_step_m > 0, "max_step_m", "must be > 0");
  require(c.button_report_hold_s >= 0, "button_report_hold_s", "must be >= 0");
  require(c.button_force_jitter >= 0 && c.button_force_jitter <= 0.2, "button_force_jitter",
          "must be in [0, 0.2]");
  require(c.robot_stiffness_n_per_m > 0 && c.robot_mass_kg > 0 && c.robot_damping_ns_per_m >= 0,
          "robot_*", "must be positive (damping >= 0)");
  require(c.fingertip_stiffness_n_per_m > 0 && c.fingertip_mass_kg > 0 &&
              c.fingertip_damping_ns_per_m >= 0 && c.fingertip_radius_m > 0 &&
              c.fingertip_length_m > 2 * c.fingertip_radius_m && c.fingertip_max_compression_m > 0,
          "fingertip_*", "must be positive (damping >= 0, length > diameter)");
  require(c.ft_force_noise_n >= 0 && c.ft_torque_noise_nm >= 0 && c.ft_force_bias_n >= 0 &&
              c.ft_torque_bias_nm >= 0,
          "ft_*", "must be >= 0");
  require(c.protective_stop_force_n > 0, "protective_stop_force_n", "must be > 0");
  require(c.image_height >= 8 && c.image_width >= 8 && c.image_height <= 4096 && c.image_width <= 4096,
          "image_height/image_width", "must be in [8, 4096]");
  require(c.render_msaa_samples >= 0 && c.render_msaa_samples <= 16, "render_msaa_samples",
          "must be in [0, 16]");
  require(c.camera_fovy_deg > 1 && c.camera_fovy_deg < 170, "camera_fovy_deg", "must be in (1, 170)");
  require(c.mic_preroll_s >= 0, "mic_preroll_s", "must be >= 0");
  require(c.mic.sample_rate_hz > 0, "mic.sample_rate_hz", "must be > 0");
}

std::string cell_config_json(const CellConfig& c) {
  nlohmann::ordered_json j;
  j["button_type"] = c.button_type;
  j["button_xy_m"] = c.button_xy_m;
  j["button_force_jitter"] = c.button_force_jitter;
  j["timestep_s"] = c.timestep_s;
  j["control_rate_hz"] = c.control_rate_hz;
  j["max_step_m"] = c.max_step_m;
  j["button_report_hold_s"] = c.button_report_hold_s;
  j["robot_stiffness_n_per_m"] = c.robot_stiffness_n_per_m;
  j["robot_mass_kg"] = c.robot_mass_kg;
  j["robot_damping_ns_per_m"] = c.robot_damping_ns_per_m;
  j["fingertip_stiffness_n_per_m"] = c.fingertip_stiffness_n_per_m;
  j["fingertip_damping_ns_per_m"] = c.fingertip_damping_ns_per_m;
  j["fingertip_mass_kg"] = c.fingertip_mass_kg;
  j["fingertip_radius_m"] = c.fingertip_radius_m;
  j["fingertip_length_m"] = c.fingertip_length_m;
  j["fingertip_max_compression_m"] = c.fingertip_max_compression_m;
  j["ft_force_noise_n"] = c.ft_force_noise_n;
  j["ft_torque_noise_nm"] = c.ft_torque_noise_nm;
  j["ft_force_bias_n"] = c.ft_force_bias_n;
  j["ft_torque_bias_nm"] = c.ft_torque_bias_nm;
  j["protective_stop_force_n"] = c.protective_stop_force_n;
  j["image_height"] = c.image_height;
  j["image_width"] = c.image_width;
  j["render"] = c.render;
  j["randomize_visuals"] = c.randomize_visuals;
  j["render_shadows"] = c.render_shadows;
  j["render_msaa_samples"] = c.render_msaa_samples;
  j["camera_fovy_deg"] = c.camera_fovy_deg;
  j["camera_pos_m"] = c.camera_pos_m;
  j["camera_target_m"] = c.camera_target_m;
  j["synthesize_audio"] = c.synthesize_audio;
  j["mic_preroll_s"] = c.mic_preroll_s;
  const audio::MicrophoneConfig& m = c.mic;
  j["mic"] = {{"sample_rate_hz", m.sample_rate_hz},
              {"bits", m.bits},
              {"room_noise_db_min", m.room_noise_db_min},
              {"room_noise_db_max", m.room_noise_db_max},
              {"room_lowpass_hz", m.room_lowpass_hz},
              {"motor_base_hz", m.motor_base_hz},
              {"motor_hz_per_mps", m.motor_hz_per_mps},
              {"motor_pitch_jitter", m.motor_pitch_jitter},
              {"motor_full_speed_mps", m.motor_full_speed_mps},
              {"motor_hum_gain", m.motor_hum_gain},
              {"motor_noise_gain", m.motor_noise_gain},
              {"motor_noise_center_hz", m.motor_noise_center_hz},
              {"rub_gain", m.rub_gain},
              {"rub_center_hz", m.rub_center_hz},
              {"distractor_rate_hz", m.distractor_rate_hz},
              {"distractor_gain", m.distractor_gain},
              {"highpass_hz", m.highpass_hz},
              {"lowpass_hz", m.lowpass_hz}};
  // the button type as resolved from its file, so a dataset describes its button by value
  const ButtonType b = load_button_type(c.button_type);
  const ButtonMechanics& bm = b.mechanics;
  const ButtonGeometry& bg = b.geometry;
  nlohmann::ordered_json modes = nlohmann::ordered_json::array();
  for (const audio::ClickMode& mode : b.sound.modes)
    modes.push_back({{"freq_hz", mode.freq_hz}, {"decay_s", mode.decay_s}, {"amplitude", mode.amplitude}});
  j["button"] = {
      {"name", b.name},
      {"mechanics",
       {{"preload_n", bm.preload_n},
        {"actuation_force_n", bm.actuation_force_n},
        {"actuation_travel_m", bm.actuation_travel_m},
        {"snap_force_n", bm.snap_force_n},
        {"snap_travel_m", bm.snap_travel_m},
        {"bottom_force_n", bm.bottom_force_n},
        {"max_travel_m", bm.max_travel_m},
        {"contact_make_travel_m", bm.contact_make_travel_m},
        {"contact_break_travel_m", bm.contact_break_travel_m},
        {"release_click_travel_m", bm.release_click_travel_m},
        {"cap_mass_kg", bm.cap_mass_kg},
        {"damping_ns_per_m", bm.damping_ns_per_m}}},
      {"geometry",
       {{"cap_radius_m", bg.cap_radius_m},
        {"cap_height_m", bg.cap_height_m},
        {"housing_half_size_m", bg.housing_half_size_m},
        {"housing_height_m", bg.housing_height_m},
        {"cap_protrusion_m", bg.cap_protrusion_m}}},
      {"visual", {{"cap_rgb", b.visual.cap_rgb}, {"housing_rgb", b.visual.housing_rgb}}},
      {"sound",
       {{"modes", modes},
        {"freq_jitter", b.sound.freq_jitter},
        {"decay_jitter", b.sound.decay_jitter},
        {"amp_jitter", b.sound.amp_jitter},
        {"release_gain", b.sound.release_gain},
        {"tap_gain", b.sound.tap_gain},
        {"bottom_out_gain", b.sound.bottom_out_gain},
        {"click_noise", b.sound.click_noise}}}};
  return j.dump();
}

std::string image_size_text(int height, int width) { return std::to_string(height) + "x" + std::to_string(width); }

void parse_image_size(const std::string& text, int& height, int& width) {
  std::smatch m;
  if (!std::regex_match(text, m, std::regex(R"(([1-9]\d{0,4})x([1-9]\d{0,4}))")))
    throw "must look like 240x320 (height x width, each 1..99999), got '" + text + "'";
  height = std::stoi(m[1]);
  width = std::stoi(m[2]);
}

}  // namespace ipress::sim
