// Physics of the simulated cell: the force-travel curve measured at the F/T sensor, the switch
// hysteresis in the closed loop, the protective stop, the sensor noise, rendering in two threads.
#include "ipress/sim/sim_cell.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <thread>

#include "ipress/base/error.h"
#include "ipress/cell/rollout.h"

using namespace ipress;
using namespace ipress::sim;
using namespace ipress::audio;

namespace {

CellConfig quiet_config() {
  CellConfig c;
  c.render = false;
  c.synthesize_audio = false;
  c.ft_force_noise_n = 0;
  c.ft_torque_noise_nm = 0;
  c.ft_force_bias_n = 0;
  c.ft_torque_bias_nm = 0;
  c.button_force_jitter = 0;
  return c;
}

// Presses the button slowly (0.1 mm per 100-ms tick = 1 mm/s) from 2 mm above the cap to depth_m
// below it, then retracts as slowly; returns every physics sample.
std::vector<PhysicsSample> slow_press(SimCell& cell, double depth_m) {
  const auto top = cell.button_top_pos();
  cell.reset(7, {top[0], top[1], top[2] + 0.002});
  std::vector<PhysicsSample> all;
  const int n = static_cast<int>(std::lround((0.002 + depth_m) / 1e-4));
  for (int dir : {-1, +1})
    for (int i = 0; i < n; ++i) {
      cell.step({0, 0, dir * 1e-4});
      all.insert(all.end(), cell.last_trace().begin(), cell.last_trace().end());
    }
  return all;
}

}  // namespace

TEST(SimCell, QuasiStaticPressReproducesTheForceTravelCurveAtTheSensor) {
  SimCell cell(quiet_config());
  const ButtonMechanics& m = cell.button().mechanics;
  const auto trace = slow_press(cell, 0.005);
  // Where the cap moves slowly (quasi-static: |v| < 2 mm/s over +-10 ms, i.e. not during the snap
  // or its ringing) the sensor must read the curve at the cap's travel within 0.2 N (the cap's own
  // weight, 0.04 N, and damping make the difference).
  int rising = 0, after_snap = 0, bottom = 0;
  double worst = 0;
  for (size_t i = 10; i + 10 < trace.size(); ++i) {
    const PhysicsSample& p = trace[i];
    bool slow = true;
    for (size_t k = i - 10; k <= i + 10; ++k) slow = slow && std::abs(trace[k].cap_velocity_mps) < 0.002;
    if (p.contact_force_n <= 0 || !slow) continue;
    if (p.cap_travel_m < 1e-5 || p.cap_travel_m > m.max_travel_m - 1e-5) continue;  // at a stop
    const double err = std::abs(p.press_force_n - button_force_n(m, p.cap_travel_m));
    worst = std::max(worst, err);
    EXPECT_LT(err, 0.2) << "travel " << p.cap_travel_m << " force " << p.press_force_n;
    if (p.cap_travel_m > 0.2e-3 && p.cap_travel_m < m.actuation_travel_m) ++rising;
    if (p.cap_travel_m > m.snap_travel_m && p.cap_travel_m < m.max_travel_m - 1e-4) ++after_snap;
  }
  for (const auto& p : trace) bottom += p.cap_travel_m > m.max_travel_m - 1e-4 ? 1 : 0;
  EXPECT_GT(rising, 500);      // the rising branch up to the peak was traced
  EXPECT_GT(after_snap, 300);  // and the branch after the snap
  EXPECT_GT(bottom, 100);      // the cap reached the hard stop
  // the peak force seen at the sensor before the snap is the actuation force
  double peak_before_snap = 0;
  for (const auto& p : trace) {
    if (p.cap_travel_m > m.snap_travel_m) break;
    peak_before_snap = std::max(peak_before_snap, p.press_force_n);
  }
  EXPECT_NEAR(peak_before_snap, m.actuation_force_n, 0.2);
  // the hard stop holds: travel never exceeds max travel by more than 0.1 mm even at ~9 N
  for (const auto& p : trace) EXPECT_LT(p.cap_travel_m, m.max_travel_m + 1e-4);
  std::printf("worst |F_sensor - F_curve| on the slow branches: %.3f N\n", worst);
}

TEST(SimCell, ContactSwitchesWithHysteresisAtTheConfiguredTravel) {
  SimCell cell(quiet_config());
  const ButtonMechanics& m = cell.button().mechanics;
  const auto trace = slow_press(cell, 0.005);
  bool closed = false;
  int closings = 0, openings = 0;
  double close_travel = 0, open_travel = 0;
  for (const auto& p : trace) {
    if (!closed && p.switch_closed) {
      ++closings;
      close_travel = p.cap_travel_m;
    }
    if (closed && !p.switch_closed) {
      ++openings;
      open_travel = p.cap_travel_m;
    }
    // the rule at every 1 kHz sample: closed at >= make, open below break, else unchanged
    if (p.cap_travel_m >= m.contact_make_travel_m) {
      EXPECT_TRUE(p.switch_closed);
    }
    if (p.cap_travel_m < m.contact_break_travel_m) {
      EXPECT_FALSE(p.switch_closed);
    }
    if (p.cap_travel_m >= m.contact_break_travel_m && p.cap_travel_m < m.contact_make_travel_m) {
      EXPECT_EQ(p.switch_closed, closed);
    }
    closed = p.switch_closed;
  }
  EXPECT_EQ(closings, 1);  // one press, no chatter
  EXPECT_EQ(openings, 1);
  EXPECT_GE(close_travel, m.contact_make_travel_m);
  EXPECT_LT(open_travel, m.contact_break_travel_m);
  EXPECT_FALSE(closed);
}

TEST(SimCell, AcousticEventsFollowThePhysics) {
  SimCell cell(quiet_config());
  const ButtonMechanics& m = cell.button().mechanics;
  const auto top = cell.button_top_pos();
  cell.reset(7, {top[0], top[1], top[2] + 0.002});
  std::vector<PhysicsSample> trace;
  std::vector<AcousticEvent> events;
  for (int dir : {-1, +1})
    for (int i = 0; i < 70; ++i) {
      cell.step({0, 0, dir * 1e-4});
      trace.insert(trace.end(), cell.last_trace().begin(), cell.last_trace().end());
      events.insert(events.end(), cell.last_events().begin(), cell.last_events().end());
    }
  auto first_time = [&](auto pred) {
    for (const auto& p : trace)
      if (pred(p)) return p.time_s;
    return -1.0;
  };
  const double t_touch = first_time([](const PhysicsSample& p) { return p.contact_force_n > 0; });
  const double t_snap = first_time([&](const PhysicsSample& p) { return p.cap_travel_m >= m.actuation_travel_m; });
  ASSERT_GT(t_touch, 0);
  ASSERT_GT(t_snap, t_touch);
  int onsets = 0, snaps = 0, releases = 0, bottoms = 0;
  double t_release = -1;
  for (const auto& e : events) {
    switch (e.kind) {
      case AcousticEventKind::ContactOnset:
        ++onsets;
        EXPECT_NEAR(e.time_s, t_touch, 0.0015);
        EXPECT_NEAR(e.strength, 0.001, 0.0005);  // touching at the commanded 1 mm/s
        break;
      case AcousticEventKind::Snap:
        ++snaps;
        EXPECT_NEAR(e.time_s, t_snap, 0.001);  // sub-step crossing time within the step
        EXPECT_EQ(e.strength, 1.0);
        break;
      case AcousticEventKind::Release:
        ++releases;
        t_release = e.time_s;
        break;
      case AcousticEventKind::BottomOut:
        ++bottoms;
        EXPECT_GT(e.time_s, t_snap);
        EXPECT_GE(e.strength, 0.0);
        break;
    }
  }
  EXPECT_EQ(onsets, 1);
  EXPECT_EQ(snaps, 1);
  EXPECT_EQ(releases, 1);
  EXPECT_EQ(bottoms, 1);
  // the release click happens on the way out, where the travel drops below release_click_travel_m
  const double t_out = first_time([&](const PhysicsSample& p) {
    return p.time_s > t_snap && p.cap_travel_m < m.release_click_travel_m;
  });
  EXPECT_NEAR(t_release, t_out, 0.001);
}

TEST(SimCell, ProtectiveStopTriggersWhenPushingFarTooHard) {
  SimCell cell(quiet_config());
  const auto top = cell.button_top_pos();
  cell.reset(3, {top[0], top[1], top[2] + 0.005});
  cell::Observation obs;
  int ticks = 0;
  for (; ticks < 40 && !obs.protective_stop; ++ticks) obs = cell.step({0, 0, -0.004});
  ASSERT_TRUE(obs.protective_stop);
  double max_norm = 0;
  for (const auto& p : cell.last_trace()) max_norm = std::max(max_norm, p.force_norm_n);
  EXPECT_GT(max_norm, cell.config().protective_stop_force_n);
  EXPECT_LT(max_norm, 2 * cell.config().protective_stop_force_n);  // stopped promptly
  // after the stop the robot holds: further commands are ignored
  const auto held = obs.eef_pos;
  for (int i = 0; i < 5; ++i) obs = cell.step({0, 0, -0.01});
  EXPECT_TRUE(obs.protective_stop);
  EXPECT_NEAR(obs.eef_pos[2], held[2], 5e-4);

  // through the episode loop: the episode ends as a failure
  struct PushDown : cell::Policy {
    std::array<double, 3> act(const cell::Observation&) override { return {0, 0, -0.004}; }
  } push;
  const data::EpisodeRecord rec = cell::run_episode(cell, push, {top[0], top[1], top[2] + 0.01}, 5, cell::RolloutConfig{},
                                        "tactile_12mm");
  EXPECT_TRUE(rec.protective_stop);
  EXPECT_FALSE(rec.success);
  EXPECT_LT(rec.actions.size(), 40u);
  EXPECT_EQ(rec.wrench.size(), rec.actions.size() * 100);
}

TEST(SimCell, ForceTorqueNoiseAndBiasFollowTheConfig) {
  CellConfig c = quiet_config();
  c.ft_force_noise_n = 0.05;
  c.ft_force_bias_n = 0.2;
  SimCell cell(c);
  const auto top = cell.button_top_pos();
  // at rest in free space the tared reading is bias + white noise
  std::vector<double> fz_means;
  for (uint64_t seed : {1, 2, 3, 4}) {
    cell.reset(seed, {top[0], top[1], top[2] + 0.05});
    double sum = 0, sq = 0;
    int n = 0;
    for (int t = 0; t < 10; ++t)
      for (const auto& w : cell.step({0, 0, 0}).wrench) {
        sum += w[2];
        sq += w[2] * w[2];
        ++n;
      }
    const double mean = sum / n, sd = std::sqrt(sq / n - mean * mean);
    EXPECT_NEAR(sd, 0.05, 0.005);  // 1000 samples: sd of the sd estimate ~2 %
    fz_means.push_back(mean);
  }
  // the bias is drawn per episode: different seeds, different offsets
  EXPECT_GT(std::abs(fz_means[0] - fz_means[1]) + std::abs(fz_means[2] - fz_means[3]), 0.01);
}

TEST(SimCell, TwoRenderersInTwoThreadsGiveTheSerialImages) {
  CellConfig c;
  c.synthesize_audio = false;
  c.image_height = 60;
  c.image_width = 80;
  auto run = [&](uint64_t seed, std::vector<uint8_t>& out) {
    SimCell cell(c);
    const auto top = cell.button_top_pos();
    cell.reset(seed, {top[0] + 0.01, top[1], top[2] + 0.04});
    cell::Observation obs;
    for (int i = 0; i < 5; ++i) obs = cell.step({-0.002, 0, -0.005});
    out = obs.rgb;
  };
  std::vector<uint8_t> serial_a, serial_b, par_a, par_b;
  run(11, serial_a);
  run(12, serial_b);
  std::thread ta([&] { run(11, par_a); });
  std::thread tb([&] { run(12, par_b); });
  ta.join();
  tb.join();
  ASSERT_EQ(serial_a.size(), 60u * 80 * 3);
  EXPECT_EQ(par_a, serial_a);
  EXPECT_EQ(par_b, serial_b);
  EXPECT_NE(serial_a, serial_b);
}

TEST(SimCell, ButtonForcesVaryPerEpisodeByTheConfiguredJitter) {
  CellConfig c = quiet_config();
  c.button_force_jitter = 0.04;
  SimCell cell(c);
  const double nominal = cell.button().mechanics.actuation_force_n;
  double sum = 0, sq = 0;
  const int n = 40;
  for (int seed = 0; seed < n; ++seed) {
    cell.reset(seed, {0, 0, 0.05});
    const double rel = cell.episode_mechanics().actuation_force_n / nominal - 1.0;
    EXPECT_NEAR(cell.episode_mechanics().snap_force_n / cell.button().mechanics.snap_force_n - 1.0, rel, 1e-12);
    sum += rel;
    sq += rel * rel;
  }
  const double sd = std::sqrt(sq / n - (sum / n) * (sum / n));
  EXPECT_NEAR(sd, 0.04, 0.015);  // 40 draws: the sd estimate is within ~+-25 % at 2 sigma
  EXPECT_NEAR(sum / n, 0.0, 0.02);
}

TEST(SimCell, TheMicrophoneHearsTheSnapWhereThePhysicsSnaps) {
  CellConfig c = quiet_config();
  c.synthesize_audio = true;
  c.mic.distractor_rate_hz = 0;  // nothing but the cell's own sounds
  SimCell cell(c);
  const ButtonMechanics& m = cell.button().mechanics;
  const auto top = cell.button_top_pos();
  const cell::Observation first = cell.reset(9, {top[0], top[1], top[2] + 0.002});
  const size_t preroll = first.mic.size();
  EXPECT_EQ(preroll, 144000u);
  std::vector<float> mic = first.mic;
  double t_snap = -1;
  for (int i = 0; i < 60; ++i) {
    const cell::Observation obs = cell.step({0, 0, -1e-4});
    ASSERT_EQ(obs.mic.size(), 4800u);
    mic.insert(mic.end(), obs.mic.begin(), obs.mic.end());
    for (const auto& p : cell.last_trace())
      if (t_snap < 0 && p.cap_travel_m >= m.actuation_travel_m) t_snap = p.time_s;
  }
  ASSERT_GT(t_snap, 0.5);
  auto rms = [&](double t0, double t1) {
    const size_t a = preroll + static_cast<size_t>(t0 * 48000), b = preroll + static_cast<size_t>(t1 * 48000);
    double e = 0;
    for (size_t i = a; i < b; ++i) e += double(mic[i]) * mic[i];
    return std::sqrt(e / (b - a));
  };
  const double click = rms(t_snap - 0.002, t_snap + 0.010);
  const double before = rms(t_snap - 0.3, t_snap - 0.1);
  std::printf("mic RMS: 12 ms at the snap %.2e, 200 ms before %.2e\n", click, before);
  EXPECT_GT(click, 5 * before);  // the click stands > 14 dB above the slow-pressing background
}

TEST(SimCell, BadInputIsRejected) {
  CellConfig c = quiet_config();
  c.button_type = "no_such_button";
  EXPECT_THROW(SimCell{c}, ipress::Error);
  c = quiet_config();
  c.timestep_s = 0.01;
  EXPECT_THROW(SimCell{c}, ipress::Error);
  c = quiet_config();
  c.control_rate_hz = 7;  // 1000 / 7 is not whole
  EXPECT_THROW(SimCell{c}, ipress::Error);
  // a fingertip spring far too stiff for the 1 kHz step diverges: an error, not a silent reset
  c = quiet_config();
  c.fingertip_stiffness_n_per_m = 1e9;
  c.fingertip_damping_ns_per_m = 0;
  {
    SimCell stiff(c);
    std::string msg;
    try {
      stiff.reset(1, {0, 0, 0.02});
      for (int i = 0; i < 50; ++i) stiff.step({0, 0, -0.002});
    } catch (const ipress::Error& e) {
      msg = e.what();
    }
    EXPECT_TRUE(msg.find("diverged") != std::string::npos || msg.find("unstable") != std::string::npos) << msg;
  }
  SimCell cell(quiet_config());
  EXPECT_THROW(cell.step({0, 0, 0}), ipress::Error);                  // before reset
  EXPECT_THROW(cell.reset(1, {0, 0, 0.001}), ipress::Error);          // inside the button
  cell.reset(1, {0, 0, 0.05});
  EXPECT_THROW(cell.step({0, NAN, 0}), ipress::Error);
}

TEST(SimCell, ConfigJsonHoldsEveryParameter) {
  CellConfig c;
  c.fingertip_stiffness_n_per_m = 4321;
  c.button_type = "arcade_24mm";
  const auto j = nlohmann::json::parse(cell_config_json(c));
  EXPECT_EQ(j.at("button_type"), "arcade_24mm");
  EXPECT_EQ(j.at("fingertip_stiffness_n_per_m"), 4321);
  EXPECT_EQ(j.at("protective_stop_force_n"), 30);
  EXPECT_EQ(j.at("mic").at("sample_rate_hz"), 48000);
  EXPECT_GE(j.size(), 30u);
}
