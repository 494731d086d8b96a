#pragma once
// The task-side interface of a button-pressing cell. The simulator (sim/sim_cell.h) implements it;
// a real robot backend (UR3e + wrist camera + fingertip mic + instrumented button) could implement
// the same calls. The task/learning code only ever talks to a Cell.
#include <array>
#include <cstdint>
#include <vector>

namespace ipress::cell {

/// What the cell reports at a control tick.
struct Observation {
  int step = 0;          // control ticks since reset (0 = the reset observation)
  double time_s = 0.0;   // step / control_rate_hz
  int image_height = 0;
  int image_width = 0;
  std::vector<uint8_t> rgb;             // (H,W,3) wrist camera, row 0 = top of the image
  uint8_t button_state = 0;             // the microcontroller's reported state: 1 while the switch
                                        // is closed and for CellConfig::button_report_hold_s after
  uint8_t button_contact = 0;           // latest 1 kHz sample of the switch itself (1 = closed)
  std::array<double, 3> eef_pos{};      // TCP in the cell frame [m]
  std::vector<float> mic;               // reset: the pre-roll; step: samples of the last tick
  std::vector<std::array<float, 6>> wrench;  // F/T samples of the last tick (Fx,Fy,Fz,Tx,Ty,Tz)
  double peak_fz_n = 0.0;               // max press-axis force over the last tick (bias removed)
  bool protective_stop = false;         // the force limit was exceeded; the robot stopped
};

class Cell {
 public:
  virtual ~Cell() = default;
  /// Starts an episode: the TCP at start_pos (cell frame) at rest, every randomisation drawn from
  /// seed. Returns the observation at step 0 (mic = the pre-roll, no wrench samples).
  virtual Observation reset(uint64_t seed, const std::array<double, 3>& start_pos) = 0;
  /// Commands a relative TCP displacement in the EEF frame [m] over one control period and returns
  /// the observation at its end. After a protective stop the robot holds and ignores commands.
  virtual Observation step(const std::array<double, 3>& action_m) = 0;

  virtual double control_rate_hz() const = 0;
  virtual double mic_rate_hz() const = 0;
  virtual double ft_rate_hz() const = 0;
  /// Centre of the button cap's top at rest, cell frame [m] (the task's known button location).
  virtual std::array<double, 3> button_top_pos() const = 0;
};

}  // namespace ipress::cell
