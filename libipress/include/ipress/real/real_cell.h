#pragma once
// The real cell: a UR e-Series arm (real/ur_arm.h), the wrist camera (real/camera.h), the fingertip
// microphone (real/alsa_mic.h) and the instrumented button (real/serial_button.h) behind
// cell::Cell, so the expert and the learned policies run on it through cell::run_episode.
//
// Frames: the cell frame is the robot's base frame (robot mounted upright, panel horizontal); the
// EEF frame keeps its orientation (the tool points down and is not rotated), so an action adds to
// the TCP position directly, as in the simulated cell. button_top_m is the taught cap top.
//
// A tick of step(a) (control_rate_hz, 10 Hz), on a fixed grid of tick ends T_k:
//   1. overrun rule: if the policy took longer than a tick, the ticks it missed were held (the
//      program holds when a command's duration ends) and are counted; max_overruns consecutive
//      missed ticks stop the arm and throw ipress::Error. The command then ends at the next grid
//      point at least min_command_s away.
//   2. checks before the command: action finite, at most max_step_m; target = previous target + a
//      clipped into the workspace box; speed (target - TCP) / time left capped at max_speed_mps;
//      the RTDE data not older than max_data_age_s, the link up, no safety stop.
//   3. the speed command (real/urscript.h), then wait until T_k.
//   4. the observation at T_k: the camera's newest frame, exactly samples_per_tick microphone
//      frames following the previous tick's (a drift of more than mic_resync_s against the frame
//      clock re-aligns and is counted), the button's reported state and contact at T_k, the RTDE
//      samples of the tick as the wrench (force tare removed; Fz sign so that pressing down is
//      positive, force_sign_z), the TCP position, protective_stop for any stop.
// Ctrl-C: the arm's heartbeat thread stops the arm at once (real/ur_arm.h); the next step() throws
// ipress::Interrupted, so the interrupted episode is not recorded as a finished one.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ipress/cell/cell.h"
#include "ipress/real/alsa_mic.h"
#include "ipress/real/camera.h"
#include "ipress/real/serial_button.h"
#include "ipress/real/ur_arm.h"

namespace ipress::real {

struct RealCellConfig {
  UrArmConfig arm;
  CameraConfig camera;
  AlsaMicConfig mic;
  SerialButtonConfig button;
  std::string button_type = "real";  // the episodes' button_type attribute
  double control_rate_hz = 10.0;

  // taught (ipress cell-teach): the cap top and the expert's start box above it
  bool taught = false;
  std::array<double, 3> button_top_m{};
  double start_half_xy_m = 0.04, start_min_height_m = 0.04, start_max_height_m = 0.10;

  // safety, checked before every command
  std::array<double, 3> workspace_min_m{}, workspace_max_m{};  // box the target stays in (base frame)
  double max_speed_mps = 0.05;
  double max_step_m = 0.02;
  int max_overruns = 3;           // consecutive missed ticks before the cell stops the arm
  double min_command_s = 0.02;
  double max_data_age_s = 0.05;   // RTDE samples older than this at a tick: the link is down
  double force_sign_z = 1.0;      // +1: the controller's Fz is positive when the finger presses down

  // episode start
  double mic_preroll_s = 3.0;
  double reach_tolerance_m = 0.001;
  double reset_timeout_s = 30.0;
  double settle_s = 0.3;          // at rest before the force tare
  double mic_resync_s = 0.01;
};

/// Throws ipress::Error naming source and the first invalid parameter (an untaught cell, a start
/// box outside the workspace, ...).
void validate_real_cell_config(const RealCellConfig& config, const std::string& source);
/// The config as JSON (every field; the file `cell-teach` writes), and back: missing keys keep
/// their defaults, unknown keys and wrong types are errors naming source and the key.
std::string real_cell_config_json(const RealCellConfig& config);
RealCellConfig parse_real_cell_config(const std::string& json_text, const std::string& source);
RealCellConfig load_real_cell_config(const std::string& path);
/// "ur://HOST[:PORT]" -> host and RTDE port into config.arm; ipress::Error for another form.
void apply_cell_url(const std::string& url, RealCellConfig& config);

/// The /data attr env of datasets made in the real cell: {"kind": "real_cell", "real_cell": the
/// config, "expert": expert_json}. It has no "cell" member, so nothing rebuilds it as a simulator.
std::string real_cell_env_json(const RealCellConfig& config, const std::string& expert_json);
/// True if an env (the /data attr) describes a real cell.
bool is_real_cell_env(const std::string& env_json);

/// What a tick did, for the bench and the episode's log.
struct TickRecord {
  double late_s = 0;            // wake-up time minus the tick's grid time
  double observe_s = 0;         // step() returned this long after the tick (the observation's latency)
  double called_s = 0;          // step() was called this long after the previous tick (observation + policy)
  double frame_age_s = 0;       // tick time minus the camera frame's receive time
  double mic_offset_frames = 0; // the frame clock's frame at the tick minus the block's end
  double button_age_s = 0;      // tick time minus the button's newest line
  int wrench_samples = 0;
  int missed_ticks = 0;
};

struct RealCellStats {
  int64_t ticks = 0, overruns = 0, workspace_clips = 0, speed_caps = 0, mic_resyncs = 0;
};

class RealCell : public cell::Cell {
 public:
  /// Connects every device (ipress::Error naming the device that failed) and waits for the
  /// program to run.
  explicit RealCell(const RealCellConfig& config);
  ~RealCell() override;

  cell::Observation reset(uint64_t seed, const std::array<double, 3>& start_pos) override;
  cell::Observation step(const std::array<double, 3>& action_m) override;
  double control_rate_hz() const override { return cfg_.control_rate_hz; }
  double mic_rate_hz() const override { return cfg_.mic.rate_hz; }
  double ft_rate_hz() const override { return cfg_.arm.rtde_frequency_hz; }
  std::array<double, 3> button_top_pos() const override { return cfg_.button_top_m; }

  const RealCellConfig& config() const { return cfg_; }
  const std::vector<TickRecord>& ticks() const { return ticks_; }
  RealCellStats stats() const { return stats_; }
  UrArm& arm() { return *arm_; }

 private:
  void check_link(const char* when);
  cell::Observation observe(double tick_s, double from_s);
  std::array<double, 3> tcp() const;

  RealCellConfig cfg_;
  std::unique_ptr<UrArm> arm_;
  std::unique_ptr<Camera> camera_;
  std::unique_ptr<AlsaMic> mic_;
  std::unique_ptr<SerialButton> button_;
  std::array<double, 3> target_{};
  double tick_end_s_ = 0;
  int64_t next_mic_frame_ = 0;
  int step_ = -1, consecutive_missed_ = 0;  // -1: not reset yet
  std::vector<TickRecord> ticks_;
  RealCellStats stats_;
};

}  // namespace ipress::real
