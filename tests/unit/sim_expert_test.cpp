// The automated expert over many seeds, what the wrist camera sees, and determinism of the record.
#include "ipress/sim/expert.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "ipress/base/error.h"
#include "ipress/sim/sim_cell.h"

using namespace ipress;
using namespace ipress::sim;

namespace {

// Pixels of the cap's colour family (the default cap is red; randomisation keeps the hue).
int red_pixels(const uint8_t* rgb, int n_pixels) {
  int n = 0;
  for (int i = 0; i < n_pixels; ++i) {
    const int r = rgb[3 * i], g = rgb[3 * i + 1], b = rgb[3 * i + 2];
    n += (r > 90 && r > 2 * g && r > 2 * b) ? 1 : 0;
  }
  return n;
}

}  // namespace

TEST(SimExpert, PressesAndRetractsEveryTimeWithAPaperLikePeakForce) {
  CellConfig c;
  c.render = false;  // this test is about the motion and the forces
  c.synthesize_audio = false;
  ExpertConfig e;
  SimCell cell(c);
  const auto top = cell.button_top_pos();
  std::vector<double> peaks, retract_speeds;
  for (uint64_t seed = 100; seed < 124; ++seed) {
    const data::EpisodeRecord r = run_expert_episode(cell, e, seed);
    SCOPED_TRACE("seed " + std::to_string(seed));
    ASSERT_TRUE(r.success);
    EXPECT_TRUE(r.pressed && r.retracted);
    EXPECT_FALSE(r.protective_stop || r.timeout);
    const size_t T = r.actions.size();
    ASSERT_GT(r.press_step, 0);
    ASSERT_LT(static_cast<size_t>(r.press_step), T);
    // the instrumented state: 0 before the press, 1 at press_step
    for (int t = 0; t < r.press_step; ++t) EXPECT_EQ(r.button_state[t], 0);
    EXPECT_EQ(r.button_state[r.press_step], 1);
    // the raw switch closes at the press tick and opens again once the finger retracts; the reported
    // state holds the press for button_report_hold_s (3 s: longer than the rest of the episode)
    ASSERT_EQ(r.button_contact.size(), T);
    EXPECT_EQ(r.button_contact[r.press_step], 1);
    int contact_ticks = 0;
    for (size_t t = 0; t < T; ++t) {
      contact_ticks += r.button_contact[t];
      EXPECT_LE(r.button_contact[t], r.button_state[t]) << "t " << t;
      if (t >= static_cast<size_t>(r.press_step)) {
        EXPECT_EQ(r.button_state[t], 1) << "t " << t;
      }
    }
    EXPECT_LE(contact_ticks, 2);
    EXPECT_LT(static_cast<double>(T - r.press_step) / r.control_rate_hz, c.button_report_hold_s);
    // start inside the box
    EXPECT_LE(std::abs(r.eef_pos[0][0] - top[0]), e.start_half_xy_m + 1e-4);
    EXPECT_LE(std::abs(r.eef_pos[0][1] - top[1]), e.start_half_xy_m + 1e-4);
    EXPECT_GE(r.eef_pos[0][2] - top[2], e.start_min_height_m - 1e-3);
    EXPECT_LE(r.eef_pos[0][2] - top[2], e.start_max_height_m + 1e-3);
    // slow final descent: the tick before the press moved down at most the max descent speed
    const double vz = (r.eef_pos[r.press_step][2] - r.eef_pos[r.press_step - 1][2]) * r.control_rate_hz;
    EXPECT_LT(std::abs(vz), e.descent_speed_max_mps + 0.002);
    // retract at the press tick, then the TCP ends well above the button
    EXPECT_GT(r.actions[r.press_step][2], 0.0f);
    EXPECT_GT(r.eef_pos.back()[2] - top[2], e.rollout.retract_height_m);
    // the retraction's speed (the commanded step two ticks after the press, well before the goal
    // height) lies in the drawn range
    const auto& ar = r.actions[r.press_step + 2];
    const double vr = std::sqrt(ar[0] * ar[0] + ar[1] * ar[1] + ar[2] * ar[2]) * r.control_rate_hz;
    EXPECT_GE(vr, e.retract_speed_min_mps - 1e-6);
    EXPECT_LE(vr, e.retract_speed_max_mps + 1e-6);
    retract_speeds.push_back(vr);
    // every action within the expert's max step
    for (const auto& a : r.actions)
      EXPECT_LE(std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), e.max_step_m + 1e-6);
    // streams cover the T control periods
    EXPECT_EQ(r.wrench.size(), T * 100);
    EXPECT_EQ(r.mic.size(), static_cast<size_t>(r.mic_preroll_samples) + T * 4800);
    EXPECT_GE(r.mic_preroll_samples, 3 * 48000);
    EXPECT_EQ(r.wrist_rgb.size(), T * r.image_height * r.image_width * 3);
    peaks.push_back(r.peak_fz_n);
  }
  std::sort(peaks.begin(), peaks.end());
  const double median = 0.5 * (peaks[11] + peaks[12]);
  std::printf("expert peak Fz over 24 seeds: min %.3f median %.3f max %.3f N (paper 3.41 N)\n", peaks.front(),
              median, peaks.back());
  EXPECT_GT(median, 2.5);
  EXPECT_LT(median, 4.5);
  // drawn per episode, not one speed for all (a click detector would learn its sound)
  std::sort(retract_speeds.begin(), retract_speeds.end());
  EXPECT_GT(retract_speeds.back() - retract_speeds.front(), 0.5 * (e.retract_speed_max_mps - e.retract_speed_min_mps));
}

TEST(SimExpert, ZeroReportHoldGivesTheRawSwitchAndAShorterHoldEndsOnTime) {
  CellConfig c;
  c.render = false;
  c.synthesize_audio = false;
  ExpertConfig e;
  e.hold_s = 2.0;  // long enough for a 0.5-s report hold to end inside the episode
  for (double hold : {0.0, 0.5}) {
    c.button_report_hold_s = hold;
    SimCell cell(c);
    const data::EpisodeRecord r = run_expert_episode(cell, e, 7);
    SCOPED_TRACE("hold " + std::to_string(hold));
    ASSERT_TRUE(r.success);
    int last_contact = -1;
    for (size_t t = 0; t < r.button_contact.size(); ++t)
      if (r.button_contact[t]) last_contact = static_cast<int>(t);
    ASSERT_GE(last_contact, r.press_step);
    if (hold == 0.0) {
      EXPECT_EQ(r.button_state, r.button_contact);
    } else {
      // reported until hold after the last closed 1 kHz sample, which lies within the tick after the
      // last closed observation: ticks up to last_contact + 4 are 1, from +6 on 0 (+5 depends on
      // where in that tick the switch opened)
      for (int t = r.press_step; t <= last_contact + 4; ++t) EXPECT_EQ(r.button_state[t], 1) << "t " << t;
      for (size_t t = last_contact + 6; t < r.button_state.size(); ++t) EXPECT_EQ(r.button_state[t], 0) << "t " << t;
    }
  }
}

TEST(SimExpert, TheArcadeButtonNeedsMoreForce) {
  CellConfig c;
  c.render = false;
  c.synthesize_audio = false;
  c.button_type = "arcade_24mm";
  const data::EpisodeRecord r = run_expert_episode(c, ExpertConfig{}, 5);
  EXPECT_TRUE(r.success);
  EXPECT_EQ(r.button_type, "arcade_24mm");
  EXPECT_GT(r.peak_fz_n, 3.6);  // its actuation force is 4.2 N (tactile: 3.0 N)
}

TEST(SimExpert, ImagesChangeOnApproachAndTheFingertipHidesTheCapAtContact) {
  CellConfig c;
  c.synthesize_audio = false;
  c.image_height = 120;
  c.image_width = 160;
  for (uint64_t seed : {1, 2}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const data::EpisodeRecord r = run_expert_episode(c, ExpertConfig{}, seed);
    ASSERT_TRUE(r.success);
    const int px = r.image_height * r.image_width;
    auto frame = [&](int t) { return r.wrist_rgb.data() + static_cast<size_t>(t) * px * 3; };
    const int p = r.press_step;
    // the cap in view during the approach: its largest apparent size before the press
    int approach_max = 0;
    for (int t = 0; t < p; ++t) approach_max = std::max(approach_max, red_pixels(frame(t), px));
    const int first = red_pixels(frame(0), px);
    const int at_contact = red_pixels(frame(p), px);
    std::printf("seed %d: cap pixels at start %d, approach max %d, at the press %d\n", static_cast<int>(seed),
                first, approach_max, at_contact);
    EXPECT_GT(approach_max, 30);               // the cap is visible on the way down
    EXPECT_GT(approach_max, first);            // and grows as the camera approaches
    EXPECT_LT(at_contact, approach_max / 4);   // the fingertip hides it at contact
    // the images change as the camera moves: mean |difference| between start and pre-contact frame
    double diff = 0;
    for (int i = 0; i < px * 3; ++i) diff += std::abs(int(frame(0)[i]) - int(frame(p - 5)[i]));
    EXPECT_GT(diff / (px * 3), 5.0);
  }
}

TEST(SimExpert, SameSeedSameRecordDifferentSeedsDiffer) {
  CellConfig c;
  c.image_height = 24;
  c.image_width = 32;
  const ExpertConfig e;
  const data::EpisodeRecord a = run_expert_episode(c, e, 42);
  const data::EpisodeRecord b = run_expert_episode(c, e, 42);
  const data::EpisodeRecord d = run_expert_episode(c, e, 43);
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.wrist_rgb, b.wrist_rgb);
  EXPECT_EQ(a.button_state, b.button_state);
  EXPECT_EQ(a.eef_pos, b.eef_pos);
  EXPECT_EQ(a.mic, b.mic);
  EXPECT_EQ(a.wrench, b.wrench);
  EXPECT_EQ(a.peak_fz_n, b.peak_fz_n);
  EXPECT_EQ(a.press_step, b.press_step);
  EXPECT_NE(a.actions, d.actions);
  EXPECT_NE(a.wrench, d.wrench);
  EXPECT_NE(a.mic, d.mic);
  EXPECT_NE(a.wrist_rgb, d.wrist_rgb);
  // a reused cell gives the same record as a fresh one
  SimCell cell(c);
  run_expert_episode(cell, e, 7);
  const data::EpisodeRecord again = run_expert_episode(cell, e, 42);
  EXPECT_EQ(again.wrench, a.wrench);
  EXPECT_EQ(again.wrist_rgb, a.wrist_rgb);
  EXPECT_EQ(again.mic, a.mic);
}

TEST(SimExpert, ConfigJsonAndValidation) {
  ExpertConfig e;
  e.hold_s = 1.5;
  const auto j = nlohmann::json::parse(expert_config_json(e));
  EXPECT_EQ(j.at("hold_s"), 1.5);
  EXPECT_EQ(j.at("rollout").at("time_limit_s"), 30.0);
  EXPECT_EQ(j.size(), 17u);
  EXPECT_EQ(j.at("retract_speed_max_mps"), e.retract_speed_max_mps);
  e.descent_speed_min_mps = 0;
  EXPECT_THROW(validate_expert_config(e), ipress::Error);
  e = ExpertConfig{};
  e.retract_speed_min_mps = 0.07;  // above the max
  EXPECT_THROW(validate_expert_config(e), ipress::Error);
  e = ExpertConfig{};
  e.retract_height_m = 0.01;  // below the success criterion's height
  EXPECT_THROW(run_expert_episode(CellConfig{}, e, 1), ipress::Error);
}
