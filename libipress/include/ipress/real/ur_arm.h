#pragma once
// A UR e-Series arm over RTDE (real/rtde.h) driven through the program of real/urscript.h.
// On construction: RTDE handshake, output recipe (timestamp, actual_TCP_pose, actual_TCP_force,
// robot_mode, safety_status -- safety_mode on controllers without it -- runtime_state and the
// program's echo registers) at rtde_frequency_hz, input recipe (the program's registers), start,
// then the program is sent to the script port and a heartbeat thread increments the heartbeat
// register at heartbeat_hz. Safety, each on the reader or heartbeat thread, i.e. within a few ms
// and independent of the caller's loop:
//   - a force limit: |F| of the tared TCP force above force_limit_n -> stop (mode 2);
//   - a stop request (base/interrupt.h: Ctrl-C, SIGTERM) -> stop at the next heartbeat, before the
//     stage reaches its own safe point;
//   - a controller safety state other than normal/reduced (protective stop, e-stop, ...) is
//     reported in every sample (ArmSample::safety_stopped) and latched.
// The caller's own checks (workspace box, speed cap, stale data, overruns) are the cell's
// (real/real_cell.h). Timestamps are the host's steady clock at receipt.
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "ipress/real/rtde.h"
#include "ipress/real/urscript.h"

namespace ipress::real {

struct UrArmConfig {
  std::string host = "127.0.0.1";
  int rtde_port = rtde::kDefaultPort;
  int script_port = 30002;
  bool send_program = true;        // false: the program is already running (started from the pendant)
  double rtde_frequency_hz = 500;  // e-Series maximum
  double heartbeat_hz = 100;
  double timeout_s = 2.0;
  double force_limit_n = 25.0;     // client-side, below the robot's protective stop
  double history_s = 2.0;          // samples kept for samples_between()
  UrScriptConfig script;
};

/// Throws ipress::Error naming the first invalid parameter.
void validate_ur_arm_config(const UrArmConfig& config);

/// One RTDE output package.
struct ArmSample {
  std::chrono::steady_clock::time_point received;
  double controller_time_s = 0;      // RTDE "timestamp" (controller uptime)
  std::array<double, 6> tcp_pose{};  // x, y, z [m], rotation vector [rad], base frame
  std::array<double, 6> tcp_force{}; // Fx, Fy, Fz [N], Tx, Ty, Tz [Nm] at the TCP, base frame
  int robot_mode = -1;               // 7 = running
  int safety = 0;                    // safety_status / safety_mode: 1 normal, 2 reduced, 3 protective stop, ...
  uint32_t runtime_state = 0;        // 2 = a program is playing
  int64_t heartbeat_echo = 0, command_echo = 0, program_state = 0;  // the program's output registers
  bool safety_stopped() const { return !(safety == 1 || safety == 2); }
};

/// What the link did so far.
struct ArmLinkStats {
  int64_t packages = 0;
  int64_t late_packages = 0;   // arrived more than 2.5 periods after the previous one
  double max_gap_s = 0;        // largest interval between two packages
  int64_t heartbeats = 0, commands = 0;
  bool force_limit_tripped = false, stop_requested_tripped = false, safety_stop_seen = false;
};

class UrArm {
 public:
  /// ipress::Error naming the address and step on any failure of the handshake or program upload.
  explicit UrArm(const UrArmConfig& config);
  /// Stops the arm (mode 2), pauses streaming, closes.
  ~UrArm();
  UrArm(const UrArm&) = delete;
  UrArm& operator=(const UrArm&) = delete;

  const UrArmConfig& config() const { return cfg_; }
  const rtde::ControllerVersion& controller_version() const { return client_->controller_version(); }
  /// Names of the output variables as the controller accepted them (safety_mode if it lacks safety_status).
  const std::vector<std::string>& output_names() const { return client_->output_recipe().names; }

  /// Waits until the program echoes the current heartbeat (it is running); false after timeout_s.
  bool wait_for_program(double timeout_s);
  /// Waits for the first sample; false after timeout_s.
  bool wait_for_data(double timeout_s);

  /// A TCP speed [m/s, base frame] for duration_s, then the program holds. The caller has checked it.
  void command_speed(const std::array<double, 3>& speed_mps, double duration_s);
  /// Zero speed now (the program keeps running).
  void hold();
  /// Stops the arm and ends the program (mode 2); latched, later commands are ignored.
  void stop(const std::string& why);
  bool stopped() const { return stopped_.load(); }
  std::string stop_reason() const;

  /// Force offset removed before the force limit check (the mean of recent samples at rest).
  void set_force_tare(const std::array<double, 3>& tare_n);
  std::array<double, 3> force_tare() const;

  bool has_sample() const;
  ArmSample latest() const;
  /// Samples received in [from, to).
  std::vector<ArmSample> samples_between(std::chrono::steady_clock::time_point from,
                                         std::chrono::steady_clock::time_point to) const;
  /// False once the link failed; link_error() says why.
  bool link_ok() const { return client_->connected(); }
  std::string link_error() const { return client_->error(); }
  ArmLinkStats stats() const;
  std::vector<rtde::TextMessage> take_messages() { return client_->take_messages(); }

 private:
  void on_data(std::chrono::steady_clock::time_point t, const std::vector<rtde::FieldValue>& v);
  void send_inputs_locked();
  void heartbeat_loop();

  UrArmConfig cfg_;
  std::unique_ptr<rtde::Client> client_;
  std::vector<int> index_;  // output recipe positions of the fields ArmSample needs
  mutable std::mutex mutex_;
  std::deque<ArmSample> history_;
  ArmLinkStats stats_;
  std::chrono::steady_clock::time_point last_received_{};
  // the input registers' current values
  int64_t heartbeat_ = 0, seq_ = 0, mode_ = 0;
  std::array<double, 4> speed_{};  // vx, vy, vz, duration
  std::array<double, 3> tare_{};
  std::string stop_reason_;
  std::atomic<bool> stopped_{false}, quit_{false};
  std::thread heartbeat_thread_;
};

}  // namespace ipress::real
