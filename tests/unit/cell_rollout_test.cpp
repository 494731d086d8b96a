// The generic episode loop: lengths of the streams, how episodes end, and the outcome flags.
#include "ipress/cell/rollout.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "ipress/base/error.h"
#include "ipress/sim/sim_cell.h"

using namespace ipress;
using namespace ipress::sim;
using namespace ipress::cell;

namespace {

CellConfig small_config() {
  CellConfig c;
  c.image_height = 16;
  c.image_width = 24;
  c.synthesize_audio = false;
  return c;
}

struct HoldStill : cell::Policy {
  int calls = 0;
  int stop_after = -1;  // finished() after this many actions (-1: never)
  std::array<double, 3> act(const cell::Observation&) override {
    ++calls;
    return {0, 0, 0};
  }
  bool finished() const override { return stop_after >= 0 && calls >= stop_after; }
};

// Reports as its model input the step count and its double (or, from `widen_at`, one more value).
struct Counting : HoldStill {
  int widen_at = -1;
  std::vector<float> last_input() const override {
    std::vector<float> v = {float(calls), 2.0f * float(calls)};
    if (widen_at >= 0 && calls > widen_at) v.push_back(0.0f);
    return v;
  }
  std::string input_kind() const override { return "logits"; }
};

// Keeps the microphone samples it is given at reset and at step 0.
struct Listening : HoldStill {
  std::vector<float> at_reset, at_step0;
  void reset(uint64_t, const cell::Observation& first) override { at_reset = first.mic; }
  std::array<double, 3> act(const cell::Observation& obs) override {
    if (calls == 0) at_step0 = obs.mic;
    return HoldStill::act(obs);
  }
};

}  // namespace

// The pre-roll reaches the policy as well as the record: a live AST fed nothing at reset hears
// 3 s of digital silence that no training window contains (issue #18: every audio strategy's first
// 30 ticks were out of distribution until this was fixed).
TEST(SimRollout, ThePolicyHearsThePreRoll) {
  CellConfig c = small_config();
  c.synthesize_audio = true;
  SimCell cell(c);
  Listening policy;
  policy.stop_after = 2;
  const data::EpisodeRecord r = cell::run_episode(cell, policy, {0, 0, 0.05}, 3, cell::RolloutConfig{}, "tactile_12mm");
  ASSERT_GT(r.mic_preroll_samples, 0);
  ASSERT_EQ(static_cast<int64_t>(policy.at_reset.size()), r.mic_preroll_samples);
  EXPECT_TRUE(std::equal(policy.at_reset.begin(), policy.at_reset.end(), r.mic.begin()));
  EXPECT_EQ(policy.at_step0, policy.at_reset);
  double energy = 0;
  for (float v : policy.at_reset) energy += double(v) * v;
  EXPECT_GT(energy, 0.0);  // room noise, not zeros
}

TEST(SimRollout, ThePolicysInputIsRecordedPerStep) {
  SimCell cell(small_config());
  Counting policy;
  policy.stop_after = 4;
  const data::EpisodeRecord r = cell::run_episode(cell, policy, {0, 0, 0.05}, 1, cell::RolloutConfig{}, "tactile_12mm");
  EXPECT_EQ(r.policy_input_kind, "logits");
  EXPECT_EQ(r.policy_input_dim, 2);
  EXPECT_EQ(r.policy_input, (std::vector<float>{1, 2, 2, 4, 3, 6, 4, 8}));  // after each act()
  // a policy without one records nothing
  HoldStill still;
  still.stop_after = 2;
  const data::EpisodeRecord none = cell::run_episode(cell, still, {0, 0, 0.05}, 1, cell::RolloutConfig{}, "tactile_12mm");
  EXPECT_TRUE(none.policy_input.empty());
  EXPECT_EQ(none.policy_input_dim, 0);
  EXPECT_EQ(none.policy_input_kind, "");
  // an input that changes size is an error, not a ragged record
  Counting widening;
  widening.stop_after = 4;
  widening.widen_at = 2;
  try {
    cell::run_episode(cell, widening, {0, 0, 0.05}, 1, cell::RolloutConfig{}, "tactile_12mm");
    FAIL() << "ragged input accepted";
  } catch (const ipress::Error& e) {
    EXPECT_NE(std::string(e.what()).find("input changed size from 2 to 3 values at step 2"), std::string::npos)
        << e.what();
  }
}

TEST(SimRollout, APolicyThatNeverPressesTimesOut) {
  SimCell cell(small_config());
  HoldStill policy;
  cell::RolloutConfig rc;
  rc.time_limit_s = 1.0;
  const auto top = cell.button_top_pos();
  const data::EpisodeRecord r = cell::run_episode(cell, policy, {top[0], top[1], top[2] + 0.03}, 9, rc, "tactile_12mm");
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
  const data::EpisodeRecord r = cell::run_episode(cell, policy, {0, 0, 0.05}, 1, cell::RolloutConfig{}, "tactile_12mm");
  EXPECT_EQ(r.actions.size(), 3u);
  EXPECT_EQ(r.wrench.size(), 300u);
  EXPECT_FALSE(r.timeout);  // it ended on its own (without a press: no success either)
  EXPECT_FALSE(r.success);
}

TEST(SimRollout, ABadTimeLimitIsRejected) {
  SimCell cell(small_config());
  HoldStill policy;
  cell::RolloutConfig rc;
  rc.time_limit_s = 0;
  EXPECT_THROW(cell::run_episode(cell, policy, {0, 0, 0.05}, 1, rc, "tactile_12mm"), ipress::Error);
}
