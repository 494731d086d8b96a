#include "ipress/real/real_cell.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include "ipress/base/error.h"
#include "ipress/base/interrupt.h"

namespace ipress::real {
namespace {

using Clock = std::chrono::steady_clock;

double now_s() { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); }
double to_s(Clock::time_point t) { return std::chrono::duration<double>(t.time_since_epoch()).count(); }
Clock::time_point to_tp(double s) {
  return Clock::time_point(std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s)));
}
void sleep_until_s(double t) { std::this_thread::sleep_until(to_tp(t)); }
double norm3(const std::array<double, 3>& v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

}  // namespace

RealCell::RealCell(const RealCellConfig& config) : cfg_(config) {
  validate_real_cell_config(cfg_, "real cell");
  // The button and the microphone first: they never move anything. The arm last.
  button_ = std::make_unique<SerialButton>(cfg_.button);
  mic_ = std::make_unique<AlsaMic>(cfg_.mic);
  camera_ = std::make_unique<Camera>(cfg_.camera);
  camera_->start();
  arm_ = std::make_unique<UrArm>(cfg_.arm);
  if (!arm_->wait_for_program(cfg_.arm.timeout_s * 2))
    throw Error("real cell: the robot program does not answer on " + cfg_.arm.host +
                " (is the robot in remote control, powered and released? " +
                (arm_->link_ok() ? std::string("RTDE is up") : arm_->link_error()) + ")");
}

// The arm first: its destructor stops it before the other devices close.
RealCell::~RealCell() { arm_.reset(); }

std::array<double, 3> RealCell::tcp() const {
  const ArmSample s = arm_->latest();
  return {s.tcp_pose[0], s.tcp_pose[1], s.tcp_pose[2]};
}

void RealCell::check_link(const char* when) {
  if (!arm_->link_ok()) throw Error("real cell: " + std::string(when) + ": " + arm_->link_error());
  const ArmSample s = arm_->latest();
  const double age = now_s() - to_s(s.received);
  if (age > cfg_.max_data_age_s) {
    arm_->stop("RTDE data stale");
    throw Error("real cell: " + std::string(when) + ": the newest RTDE data is " + std::to_string(age) +
                " s old (limit " + std::to_string(cfg_.max_data_age_s) + " s); the arm was stopped");
  }
  if (!mic_->ok()) throw Error("real cell: " + mic_->error());
  if (!button_->ok()) throw Error("real cell: " + button_->error());
  if (!camera_->ok()) throw Error("real cell: " + camera_->error());
}

cell::Observation RealCell::reset(uint64_t, const std::array<double, 3>& start) {
  for (int i = 0; i < 3; ++i)
    if (!(start[i] >= cfg_.workspace_min_m[i] && start[i] <= cfg_.workspace_max_m[i]))
      throw Error("real cell: start position outside the workspace box");
  if (arm_->stopped())
    throw Error("real cell: the arm was stopped (" + arm_->stop_reason() + "); restart the program to continue");
  const double period = 1.0 / cfg_.control_rate_hz;
  // Move to the start at the capped speed, one tick at a time (the same checks as step()).
  const double give_up = now_s() + cfg_.reset_timeout_s;
  for (;;) {
    check_link("moving to the start");
    if (arm_->latest().safety_stopped() || arm_->stopped())
      throw Error("real cell: safety stop while moving to the start (" + arm_->stop_reason() + ")");
    const std::array<double, 3> p = tcp();
    const std::array<double, 3> err = {start[0] - p[0], start[1] - p[1], start[2] - p[2]};
    if (norm3(err) < cfg_.reach_tolerance_m) break;
    if (now_s() > give_up) {
      arm_->hold();
      throw Error("real cell: the start position was not reached within " + std::to_string(cfg_.reset_timeout_s) + " s");
    }
    std::array<double, 3> v = {err[0] / period, err[1] / period, err[2] / period};
    const double speed = norm3(v);
    if (speed > cfg_.max_speed_mps)
      for (double& x : v) x *= cfg_.max_speed_mps / speed;
    arm_->command_speed(v, period);
    sleep_until_s(now_s() + period);
  }
  arm_->hold();
  sleep_until_s(now_s() + cfg_.settle_s);
  // Force tare: the mean over the settle period's last 0.2 s.
  const double t = now_s();
  const std::vector<ArmSample> rest = arm_->samples_between(to_tp(t - 0.2), to_tp(t));
  std::array<double, 3> tare{};
  for (const ArmSample& s : rest)
    for (int i = 0; i < 3; ++i) tare[i] += s.tcp_force[i] / static_cast<double>(rest.size());
  arm_->set_force_tare(tare);
  target_ = tcp();
  step_ = 0;
  consecutive_missed_ = 0;
  ticks_.clear();

  // The observation at step 0: the pre-roll ends at the current frame (right after connecting,
  // wait until the microphone has heard that long).
  const int64_t pre = static_cast<int64_t>(std::llround(cfg_.mic_preroll_s * cfg_.mic.rate_hz));
  if (!mic_->wait_for(pre + cfg_.mic.period_frames, cfg_.mic_preroll_s + 2.0))
    throw Error("real cell: " + cfg_.mic.device + ": the microphone did not deliver the " +
                std::to_string(cfg_.mic_preroll_s) + "-s pre-roll (" + (mic_->ok() ? "too slow" : mic_->error()) + ")");
  const double t0 = now_s();
  const FrameClock clock = mic_->clock();
  const int64_t end = clock.frame_at(t0);
  if (!mic_->wait_for(end, 1.0)) throw Error("real cell: " + cfg_.mic.device + ": no microphone samples");
  cell::Observation obs = observe(t0, t0);
  if (!mic_->copy(end - pre, end, obs.mic))
    throw Error("real cell: " + cfg_.mic.device + ": the microphone has not captured the " +
                std::to_string(cfg_.mic_preroll_s) + "-s pre-roll yet");
  obs.wrench.clear();
  obs.peak_fz_n = 0;
  next_mic_frame_ = end;
  tick_end_s_ = t0;
  return obs;
}

cell::Observation RealCell::step(const std::array<double, 3>& action_m) {
  if (step_ < 0) throw Error("real cell: step before reset");
  if (stop_requested()) {
    // the heartbeat thread has stopped the arm already; an interrupted episode is not recorded
    arm_->stop("stop requested");
    throw Interrupted("real cell: stopped by signal " + std::to_string(stop_signal()) +
                      " during an episode; the arm was stopped and that episode discarded (finished ones are kept: "
                      "rerun with --resume after restarting the robot program)");
  }
  const double period = 1.0 / cfg_.control_rate_hz;
  TickRecord rec;
  // 1. overrun rule
  const double now = now_s();
  const double prev_end = tick_end_s_;
  int missed = 0;
  while (prev_end + (missed + 1) * period - now < cfg_.min_command_s) ++missed;
  rec.missed_ticks = missed;
  rec.called_s = now - prev_end;
  if (missed > 0) {
    stats_.overruns += missed;
    consecutive_missed_ += missed;
    if (consecutive_missed_ >= cfg_.max_overruns) {
      arm_->stop("policy overran");
      throw Error("real cell: the policy missed " + std::to_string(consecutive_missed_) +
                  " consecutive control ticks (limit max_overruns = " + std::to_string(cfg_.max_overruns) +
                  "; the arm held, then was stopped): it is too slow for " + std::to_string(cfg_.control_rate_hz) + " Hz");
    }
  } else {
    consecutive_missed_ = 0;
  }
  const double tick = prev_end + (missed + 1) * period;

  // 2. checks before the command
  std::array<double, 3> a = action_m;
  for (double v : a)
    if (!std::isfinite(v)) {
      arm_->hold();
      throw Error("real cell: action is not finite");
    }
  const double n = norm3(a);
  if (n > cfg_.max_step_m)
    for (double& v : a) v *= cfg_.max_step_m / n;
  check_link("before the command");
  bool clipped = false;
  for (int i = 0; i < 3; ++i) {
    const double want = target_[i] + a[i];
    target_[i] = std::clamp(want, cfg_.workspace_min_m[i], cfg_.workspace_max_m[i]);
    clipped = clipped || target_[i] != want;
  }
  stats_.workspace_clips += clipped ? 1 : 0;
  const std::array<double, 3> p = tcp();
  const double left = tick - now;
  std::array<double, 3> v = {(target_[0] - p[0]) / left, (target_[1] - p[1]) / left, (target_[2] - p[2]) / left};
  const double speed = norm3(v);
  if (speed > cfg_.max_speed_mps) {
    for (double& x : v) x *= cfg_.max_speed_mps / speed;
    ++stats_.speed_caps;
  }
  const bool stopped = arm_->stopped() || arm_->latest().safety_stopped();

  // 3. command, wait for the tick's end
  if (!stopped) arm_->command_speed(v, left);
  sleep_until_s(tick);
  tick_end_s_ = tick;
  const double woke = now_s();
  rec.late_s = woke - tick;

  // 4. observe
  cell::Observation obs = observe(tick, prev_end + missed * period);
  obs.step = ++step_;
  obs.time_s = obs.step / cfg_.control_rate_hz;
  const int64_t spt = static_cast<int64_t>(std::llround(cfg_.mic.rate_hz / cfg_.control_rate_hz));
  const FrameClock clock = mic_->clock();
  const int64_t clock_end = clock.frame_at(tick);
  rec.mic_offset_frames = static_cast<double>(clock_end - (next_mic_frame_ + spt));
  if (std::abs(rec.mic_offset_frames) > cfg_.mic_resync_s * cfg_.mic.rate_hz || missed > 0) {
    // drifted, or ticks were skipped: the block is the one that ends at the tick
    next_mic_frame_ = clock_end - spt;
    ++stats_.mic_resyncs;
  }
  if (!mic_->wait_for(next_mic_frame_ + spt, 0.5) || !mic_->copy(next_mic_frame_, next_mic_frame_ + spt, obs.mic))
    throw Error("real cell: " + cfg_.mic.device + ": the microphone samples of tick " + std::to_string(step_) +
                " are missing (" + (mic_->ok() ? std::string("capture stalled") : mic_->error()) + ")");
  next_mic_frame_ += spt;
  rec.wrench_samples = static_cast<int>(obs.wrench.size());
  CameraFrame f;
  if (camera_->latest(f)) rec.frame_age_s = tick - f.time_s;
  rec.button_age_s = tick - button_->last_line_s();
  rec.observe_s = now_s() - tick;
  ticks_.push_back(rec);
  ++stats_.ticks;
  return obs;
}

// The observation at host time `tick_s`, the wrench over [from_s, tick_s).
cell::Observation RealCell::observe(double tick_s, double from_s) {
  cell::Observation obs;
  obs.image_height = cfg_.camera.out_height;
  obs.image_width = cfg_.camera.out_width;
  CameraFrame f;
  if (!camera_->latest(f)) {
    // the first frame may take a moment after opening
    const double until = now_s() + 1.0;
    while (!camera_->latest(f) && now_s() < until) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    if (f.index < 0) throw Error("real cell: " + cfg_.camera.device + ": no camera frame");
  }
  obs.rgb = std::move(f.rgb);
  obs.button_state = static_cast<uint8_t>(button_->reported_at(tick_s));
  obs.button_contact = static_cast<uint8_t>(button_->contact_at(tick_s));
  const std::array<double, 3> tare = arm_->force_tare();
  double peak = 0;
  bool any = false;
  for (const ArmSample& s : arm_->samples_between(to_tp(from_s), to_tp(tick_s))) {
    std::array<float, 6> w;
    for (int i = 0; i < 3; ++i) w[i] = static_cast<float>(s.tcp_force[i] - tare[i]);
    for (int i = 3; i < 6; ++i) w[i] = static_cast<float>(s.tcp_force[i]);
    w[2] = static_cast<float>(cfg_.force_sign_z) * w[2];
    peak = any ? std::max(peak, static_cast<double>(w[2])) : w[2];
    any = true;
    obs.wrench.push_back(w);
  }
  obs.peak_fz_n = any ? peak : 0.0;
  obs.eef_pos = tcp();
  obs.protective_stop = arm_->stopped() || arm_->latest().safety_stopped();
  return obs;
}

}  // namespace ipress::real
