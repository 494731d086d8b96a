// The generic episode loop: lengths of the streams, how episodes end, and the outcome flags.
#include "ipress/sim/rollout.h"

#include <gtest/gtest.h>

#include "ipress/core/error.h"
#include "ipress/sim/sim_cell.h"

using namespace ipress::sim;

namespace {

CellConfig small_config() {
  CellConfig c;
  c.image_height = 16;
  c.image_width = 24;
  c.synthesize_audio = false;
  return c;
}

struct HoldStill : Policy {
  int calls = 0;
  int stop_after = -1;  // finished() after this many actions (-1: never)
  std::array<double, 3> act(const Observation&) override {
    ++calls;
    return {0, 0, 0};
  }
  bool finished() const override { return stop_after >= 0 && calls >= stop_after; }
};

}  // namespace

TEST(SimRollout, APolicyThatNeverPressesTimesOut) {
  SimCell cell(small_config());
  HoldStill policy;
  RolloutConfig rc;
  rc.time_limit_s = 1.0;
  const auto top = cell.button_top_pos();
  const EpisodeRecord r = run_episode(cell, policy, {top[0], top[1], top[2] + 0.03}, 9, rc, "tactile_12mm");
  EXPECT_EQ(r.actions.size(), 10u);
  EXPECT_EQ(r.button_state.size(), 10u);
  EXPECT_EQ(r.eef_pos.size(), 10u);
  EXPECT_EQ(r.wrist_rgb.size(), 10u * 16 * 24 * 3);
  EXPECT_EQ(r.wrench.size(), 1000u);
  EXPECT_EQ(r.mic.size(), static_cast<size_t>(r.mic_preroll_samples) + 10 * 4800);
  EXPECT_TRUE(r.timeout);
  EXPECT_FALSE(r.pressed || r.retracted || r.success || r.protective_stop);
  EXPECT_EQ(r.press_step, -1);
  EXPECT_EQ(r.seed, 9u);
  EXPECT_EQ(r.button_type, "tactile_12mm");
  EXPECT_NEAR(r.eef_pos[9][2], top[2] + 0.03, 1e-3);  // held still
  EXPECT_LT(r.peak_fz_n, 0.5);                         // touched nothing (noise and bias only)
}

TEST(SimRollout, TheEpisodeEndsWhenThePolicyFinishes) {
  SimCell cell(small_config());
  HoldStill policy;
  policy.stop_after = 3;
  const EpisodeRecord r = run_episode(cell, policy, {0, 0, 0.05}, 1, RolloutConfig{}, "tactile_12mm");
  EXPECT_EQ(r.actions.size(), 3u);
  EXPECT_EQ(r.wrench.size(), 300u);
  EXPECT_FALSE(r.timeout);  // it ended on its own (without a press: no success either)
  EXPECT_FALSE(r.success);
}

TEST(SimRollout, ABadTimeLimitIsRejected) {
  SimCell cell(small_config());
  HoldStill policy;
  RolloutConfig rc;
  rc.time_limit_s = 0;
  EXPECT_THROW(run_episode(cell, policy, {0, 0, 0.05}, 1, rc, "tactile_12mm"), ipress::Error);
}
