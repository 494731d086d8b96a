// Button types: the force-travel curve, the switch hysteresis, loading and bad input.
#include "ipress/sim/button.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <string>

#include "ipress/base/error.h"

using namespace ipress;
using namespace ipress::sim;

TEST(SimButton, CurvePassesThroughItsKnotsAndIsContinuous) {
  const ButtonType b = load_button_type("tactile_12mm");
  const ButtonMechanics& m = b.mechanics;
  EXPECT_NEAR(button_force_n(m, 0.0), m.preload_n, 1e-12);
  EXPECT_NEAR(button_force_n(m, m.actuation_travel_m), m.actuation_force_n, 1e-12);
  EXPECT_NEAR(button_force_n(m, m.snap_travel_m), m.snap_force_n, 1e-12);
  EXPECT_NEAR(button_force_n(m, m.max_travel_m), m.bottom_force_n, 1e-12);
  EXPECT_NEAR(button_force_n(m, -1.0), m.preload_n, 1e-12);  // clamped
  // the task's defaults: ~0.5 N preload, ~3 N peak at ~1.5 mm, drop to ~1.2 N, stop at ~3 mm
  EXPECT_NEAR(m.preload_n, 0.5, 0.1);
  EXPECT_NEAR(m.actuation_force_n, 3.0, 0.3);
  EXPECT_NEAR(m.actuation_travel_m, 0.0015, 0.0003);
  EXPECT_NEAR(m.snap_force_n, 1.2, 0.2);
  EXPECT_NEAR(m.max_travel_m, 0.003, 0.0005);
  // continuity and bounded slope (no jumps): 1-um steps change the force by < 1.5 * max slope * 1 um
  double prev = button_force_n(m, 0.0), max_jump = 0;
  for (int i = 1; i <= 3000; ++i) {
    const double f = button_force_n(m, i * 1e-6);
    max_jump = std::max(max_jump, std::abs(f - prev));
    prev = f;
  }
  EXPECT_LT(max_jump, 1.5 * 1.5 * (m.actuation_force_n - m.snap_force_n) /
                          (m.snap_travel_m - m.actuation_travel_m) * 1e-6);
  // monotone between knots: rising to the peak, falling in the snap, rising to bottom-out
  EXPECT_LT(button_force_n(m, 0.0005), button_force_n(m, 0.0010));
  EXPECT_GT(button_force_n(m, 0.0016), button_force_n(m, 0.0019));
  EXPECT_LT(button_force_n(m, 0.0022), button_force_n(m, 0.0028));
}

TEST(SimButton, SwitchHasHysteresis) {
  ButtonMechanics m;
  ButtonSwitch sw(m);
  const double mid = 0.5 * (m.contact_break_travel_m + m.contact_make_travel_m);
  EXPECT_FALSE(sw.update(mid));  // going in: still open between break and make
  EXPECT_TRUE(sw.update(m.contact_make_travel_m));
  EXPECT_TRUE(sw.update(mid));  // coming out: still closed between break and make
  EXPECT_TRUE(sw.update(m.contact_break_travel_m));
  EXPECT_FALSE(sw.update(m.contact_break_travel_m - 1e-6));
}

TEST(SimButton, TwoTypesDifferInForceTravelAndLook) {
  const ButtonType a = load_button_type("tactile_12mm");
  const ButtonType b = load_button_type("arcade_24mm");
  EXPECT_NE(a.mechanics.actuation_force_n, b.mechanics.actuation_force_n);
  EXPECT_NE(a.mechanics.max_travel_m, b.mechanics.max_travel_m);
  EXPECT_NE(a.geometry.cap_radius_m, b.geometry.cap_radius_m);
  EXPECT_NE(a.visual.cap_rgb, b.visual.cap_rgb);
  // each file carries its own click sound (the microphone's "sound" object)
  ASSERT_FALSE(a.sound.modes.empty());
  ASSERT_FALSE(b.sound.modes.empty());
  EXPECT_NE(a.sound.modes[0].freq_hz, b.sound.modes[0].freq_hz);
  EXPECT_EQ(a.name, "tactile_12mm");
  EXPECT_FALSE(a.path.empty());
}

TEST(SimButton, UnknownTypeListsTheKnownOnes) {
  try {
    load_button_type("no_such_button");
    FAIL() << "expected ipress::Error";
  } catch (const ipress::Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("no_such_button"), std::string::npos) << msg;
    EXPECT_NE(msg.find("tactile_12mm"), std::string::npos) << msg;
    EXPECT_NE(msg.find("arcade_24mm"), std::string::npos) << msg;
  }
}

TEST(SimButton, EnvironmentVariableSelectsTheDirectory) {
  setenv("IPRESS_BUTTONS_DIR", IPRESS_SOURCE_DIR "/datasets/buttons", 1);
  EXPECT_EQ(buttons_dir(), IPRESS_SOURCE_DIR "/datasets/buttons");
  setenv("IPRESS_BUTTONS_DIR", IPRESS_SOURCE_DIR "/tests/unit", 1);  // exists, holds no buttons
  EXPECT_THROW(load_button_type("tactile_12mm"), ipress::Error);
  unsetenv("IPRESS_BUTTONS_DIR");
  EXPECT_NO_THROW(load_button_type("tactile_12mm"));
}

TEST(SimButton, InconsistentMechanicsAreRejected) {
  EXPECT_THROW(parse_button_type("{not json", "x"), ipress::Error);
  // peak below the preload
  EXPECT_THROW(parse_button_type(R"({"mechanics": {"actuation_force_n": 0.2}})", "x"), ipress::Error);
  // make below break: no hysteresis
  EXPECT_THROW(parse_button_type(R"({"mechanics": {"contact_make_travel_m": 0.001}})", "x"), ipress::Error);
  // travel knots out of order
  EXPECT_THROW(parse_button_type(R"({"mechanics": {"snap_travel_m": 0.004}})", "x"), ipress::Error);
  EXPECT_NO_THROW(parse_button_type("{}", "defaults"));
}
