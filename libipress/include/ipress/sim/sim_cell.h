#pragma once
// The MuJoCo implementation of Cell: panel + button (cap on a slide joint with the snap-action
// force-travel curve applied from the travel every 1 kHz step, hard stop = joint limit), a 3-axis
// Cartesian robot with stiff position servos whose target is interpolated linearly at every physics
// step over the control period, a compliant fingertip, an F/T sensor (MuJoCo force/torque sensors at
// a site between wrist and fingertip), an offscreen-rendered wrist camera (OSMesa; each SimCell owns
// its own GL context, so cells in different threads render independently) and the microphone.
// The model is regenerated as MJCF at every reset (per-episode visual randomisation and button force
// jitter). Every physics step fills the microphone's AcousticState and emits its events from the
// simulated state: ContactOnset (fingertip touches cap/housing/panel, impact speed), Snap (cap passes
// the actuation travel going in), Release (back out past release_click_travel_m), BottomOut (hard
// stop, impact speed); the microphone synthesises each control tick's audio from them.
// One SimCell is used by one thread at a time. ipress::Error on a bad config or start pose, a
// non-finite action, or a diverging physics state.
#include <array>
#include <memory>
#include <string>
#include <vector>

#include "ipress/cell/cell.h"
#include "ipress/sim/button.h"
#include "ipress/sim/cell_config.h"

namespace ipress::sim {

/// One physics step of the cell, for tests and diagnostics (noise-free).
struct PhysicsSample {
  double time_s = 0;            // since step 0
  double cap_travel_m = 0;      // 0 = rest, + = pressed in
  double cap_velocity_mps = 0;  // d travel / dt
  double press_force_n = 0;     // tared F/T force along the press axis (+ = pushing down), no noise
  double force_norm_n = 0;      // |tared F/T force|, what the protective stop checks
  double contact_force_n = 0;   // normal force of the fingertip's contacts
  bool switch_closed = false;   // electrical contact (with hysteresis)
  std::array<double, 3> tcp_pos{};     // measured TCP (robot axes)
  std::array<double, 3> target_pos{};  // interpolated servo target
};

class SimCell : public cell::Cell {
 public:
  /// Loads the button type and validates the config (ipress::Error on bad input).
  explicit SimCell(const CellConfig& config);
  ~SimCell() override;
  SimCell(const SimCell&) = delete;
  SimCell& operator=(const SimCell&) = delete;

  cell::Observation reset(uint64_t seed, const std::array<double, 3>& start_pos) override;
  cell::Observation step(const std::array<double, 3>& action_m) override;
  double control_rate_hz() const override;
  double mic_rate_hz() const override;
  double ft_rate_hz() const override;
  std::array<double, 3> button_top_pos() const override;

  const CellConfig& config() const;
  /// The nominal button type; episode_mechanics() = its mechanics with this episode's force jitter.
  const ButtonType& button() const;
  const ButtonMechanics& episode_mechanics() const;
  /// Physics steps of the last step() call (empty after reset).
  const std::vector<PhysicsSample>& last_trace() const;
  /// Acoustic events of the last step() call (what the microphone was given).
  const std::vector<audio::AcousticEvent>& last_events() const;
  /// Renders the wrist camera at the current state (H*W*3, row 0 = top; zeros if render is off).
  void render(std::vector<uint8_t>& rgb);
  /// The MJCF of the current episode's model.
  const std::string& model_xml() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ipress::sim
