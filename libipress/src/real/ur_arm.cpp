#include "ipress/real/ur_arm.h"

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/base/interrupt.h"

namespace ipress::real {
namespace {

using Clock = std::chrono::steady_clock;

std::string reg(const char* kind, int n) { return std::string(kind) + std::to_string(n); }

}  // namespace

void validate_ur_arm_config(const UrArmConfig& c) {
  if (c.host.empty()) throw Error("ur arm: host is empty");
  if (c.rtde_port <= 0 || c.rtde_port > 65535) throw Error("ur arm: rtde_port must be in 1..65535");
  if (c.script_port <= 0 || c.script_port > 65535) throw Error("ur arm: script_port must be in 1..65535");
  if (!(c.rtde_frequency_hz > 0 && c.rtde_frequency_hz <= 500)) throw Error("ur arm: rtde_frequency_hz must be in (0, 500]");
  if (!(c.heartbeat_hz >= 20 && c.heartbeat_hz <= 500)) throw Error("ur arm: heartbeat_hz must be in [20, 500]");
  if (!(c.timeout_s > 0)) throw Error("ur arm: timeout_s must be > 0");
  if (!(c.force_limit_n > 0)) throw Error("ur arm: force_limit_n must be > 0");
  if (!(c.history_s > 0)) throw Error("ur arm: history_s must be > 0");
  // The heartbeat must arrive several times within the program's stale window.
  const double stale_s = c.script.stale_cycles * c.script.controller_period_s;
  if (stale_s < 3.0 / c.heartbeat_hz)
    throw Error("ur arm: the program's stale window (" + std::to_string(stale_s) + " s) is shorter than three heartbeats");
  (void)urscript_program(c.script);  // its own range checks
}

UrArm::UrArm(const UrArmConfig& config) : cfg_(config) {
  validate_ur_arm_config(cfg_);
  rtde::ClientOptions co;
  co.host = cfg_.host;
  co.port = cfg_.rtde_port;
  co.timeout_s = cfg_.timeout_s;
  client_ = std::make_unique<rtde::Client>(co);
  const int b = cfg_.script.register_base;
  const std::vector<std::string> outputs = {"timestamp",     "actual_TCP_pose",          "actual_TCP_force",
                                            "robot_mode",    "safety_status",            "runtime_state",
                                            reg("output_int_register_", b), reg("output_int_register_", b + 1),
                                            reg("output_int_register_", b + 2)};
  client_->setup_outputs_with_fallback(outputs, cfg_.rtde_frequency_hz, {{"safety_status", "safety_mode"}});
  client_->setup_inputs({reg("input_int_register_", b), reg("input_int_register_", b + 1), reg("input_int_register_", b + 2),
                         reg("input_double_register_", b), reg("input_double_register_", b + 1),
                         reg("input_double_register_", b + 2), reg("input_double_register_", b + 3)});
  client_->start([this](Clock::time_point t, const std::vector<rtde::FieldValue>& v) { on_data(t, v); });
  // Registers first (mode hold, zero speed), so the program starts from a defined state.
  {
    std::lock_guard<std::mutex> lock(mutex_);
    send_inputs_locked();
  }
  if (cfg_.send_program)
    send_urscript(cfg_.host, cfg_.script_port, urscript_program(cfg_.script), cfg_.timeout_s);
  heartbeat_thread_ = std::thread([this] { heartbeat_loop(); });
}

UrArm::~UrArm() {
  if (!stopped_) stop("the cell was closed");
  quit_ = true;
  if (heartbeat_thread_.joinable()) heartbeat_thread_.join();
  if (client_->connected()) client_->pause();
  client_->close();
}

// Values of the input recipe in its order (the constructor's names).
void UrArm::send_inputs_locked() {
  auto scalar = [](double v) {
    rtde::FieldValue f;
    f.v[0] = v;
    return f;
  };
  client_->send_inputs({scalar(static_cast<double>(heartbeat_)), scalar(static_cast<double>(seq_)),
                        scalar(static_cast<double>(mode_)), scalar(speed_[0]), scalar(speed_[1]), scalar(speed_[2]),
                        scalar(speed_[3])});
}

void UrArm::on_data(Clock::time_point t, const std::vector<rtde::FieldValue>& v) {
  ArmSample s;
  s.received = t;
  s.controller_time_s = v[0].scalar();
  for (int i = 0; i < 6; ++i) {
    s.tcp_pose[i] = v[1].v[i];
    s.tcp_force[i] = v[2].v[i];
  }
  s.robot_mode = static_cast<int>(v[3].scalar());
  s.safety = static_cast<int>(v[4].scalar());
  s.runtime_state = static_cast<uint32_t>(v[5].scalar());
  s.heartbeat_echo = static_cast<int64_t>(v[6].scalar());
  s.command_echo = static_cast<int64_t>(v[7].scalar());
  s.program_state = static_cast<int64_t>(v[8].scalar());
  bool over_force = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const double period = 1.0 / cfg_.rtde_frequency_hz;
    if (stats_.packages > 0) {
      const double gap = std::chrono::duration<double>(t - last_received_).count();
      stats_.max_gap_s = std::max(stats_.max_gap_s, gap);
      if (gap > 2.5 * period) ++stats_.late_packages;
    }
    last_received_ = t;
    ++stats_.packages;
    if (s.safety_stopped()) stats_.safety_stop_seen = true;
    history_.push_back(s);
    while (!history_.empty() && std::chrono::duration<double>(t - history_.front().received).count() > cfg_.history_s)
      history_.pop_front();
    const double fx = s.tcp_force[0] - tare_[0], fy = s.tcp_force[1] - tare_[1], fz = s.tcp_force[2] - tare_[2];
    over_force = std::sqrt(fx * fx + fy * fy + fz * fz) > cfg_.force_limit_n;
  }
  if (over_force && !stopped_) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stats_.force_limit_tripped = true;
    }
    stop("client-side force limit of " + std::to_string(cfg_.force_limit_n) + " N exceeded");
  }
}

void UrArm::heartbeat_loop() {
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / cfg_.heartbeat_hz));
  auto next = Clock::now();
  while (!quit_) {
    // Ctrl-C / SIGTERM: the arm stops here, before the stage notices the request.
    if (stop_requested() && !stopped_) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        stats_.stop_requested_tripped = true;
      }
      stop("stop requested (signal " + std::to_string(stop_signal()) + ")");
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++heartbeat_;
      ++stats_.heartbeats;
      send_inputs_locked();
    }
    next += period;
    std::this_thread::sleep_until(next);
  }
}

bool UrArm::wait_for_program(double timeout_s) {
  const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s));
  while (Clock::now() < deadline && client_->connected()) {
    int64_t want;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      want = heartbeat_;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    std::lock_guard<std::mutex> lock(mutex_);
    if (!history_.empty() && history_.back().program_state == 1 && history_.back().heartbeat_echo >= want) return true;
  }
  return false;
}

bool UrArm::wait_for_data(double timeout_s) {
  const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s));
  while (Clock::now() < deadline && client_->connected()) {
    if (has_sample()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return has_sample();
}

void UrArm::command_speed(const std::array<double, 3>& v, double duration_s) {
  if (stopped_) return;
  std::lock_guard<std::mutex> lock(mutex_);
  speed_ = {v[0], v[1], v[2], duration_s};
  mode_ = 1;
  ++seq_;
  ++stats_.commands;
  send_inputs_locked();
}

void UrArm::hold() {
  if (stopped_) return;
  std::lock_guard<std::mutex> lock(mutex_);
  speed_ = {0, 0, 0, 0};
  mode_ = 0;
  ++seq_;
  send_inputs_locked();
}

void UrArm::stop(const std::string& why) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!stopped_) stop_reason_ = why;
  stopped_ = true;
  speed_ = {0, 0, 0, 0};
  mode_ = 2;
  ++seq_;
  send_inputs_locked();
}

std::string UrArm::stop_reason() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stop_reason_;
}

void UrArm::set_force_tare(const std::array<double, 3>& tare_n) {
  std::lock_guard<std::mutex> lock(mutex_);
  tare_ = tare_n;
}

std::array<double, 3> UrArm::force_tare() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return tare_;
}

bool UrArm::has_sample() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return !history_.empty();
}

ArmSample UrArm::latest() const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (history_.empty()) throw Error("ur arm: no RTDE data received from " + cfg_.host);
  return history_.back();
}

std::vector<ArmSample> UrArm::samples_between(Clock::time_point from, Clock::time_point to) const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<ArmSample> out;
  for (const ArmSample& s : history_)
    if (s.received >= from && s.received < to) out.push_back(s);
  return out;
}

ArmLinkStats UrArm::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

}  // namespace ipress::real
