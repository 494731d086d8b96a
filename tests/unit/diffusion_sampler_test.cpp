// diffusion/sampler.h against DP's SequenceSampler: window starts s in [-(To-1), L-T+Ta-1]
// (counts L - T + Ta + To - 1 per episode), replicate padding at both ends, other horizons.
#include <gtest/gtest.h>

#include "ipress/core/error.h"
#include "ipress/diffusion/sampler.h"

using namespace ipress::diffusion;

TEST(Sampler, WindowsAndPaddingDefaults) {
  SequenceSampler s({20, 16}, {});  // T 16, To 2, Ta 1: starts -1 .. L-16
  ASSERT_EQ(s.size(), size_t((20 - 16 + 1 + 1) + (16 - 16 + 1 + 1)));
  EXPECT_EQ(s.window(0).episode, 0);
  EXPECT_EQ(s.window(0).start, -1);
  EXPECT_EQ(s.window(5).start, 4);
  EXPECT_EQ(s.window(6).episode, 1);
  // first window: step -1 replicates step 0
  EXPECT_EQ(s.steps(0, 4), (std::vector<int64_t>{0, 0, 1, 2}));
  // last window of episode 0 ends exactly at L-1 (Ta = 1: no padding after)
  EXPECT_EQ(s.step(5, 15), 19);
  EXPECT_THROW(s.window(8), ipress::Error);
  EXPECT_THROW(s.step(0, 16), ipress::Error);
}

TEST(Sampler, DiffusionPolicyDefaultsTa8AndShortEpisodes) {
  SequenceSampler s({10}, {16, 2, 8});  // starts -1 .. 10-16+7 = 1
  ASSERT_EQ(s.size(), 3u);
  EXPECT_EQ(s.window(2).start, 1);
  EXPECT_EQ(s.step(2, 15), 9);  // 16 is past the end: replicate the last step
  EXPECT_EQ(s.step(2, 8), 9);
  EXPECT_EQ(s.step(2, 7), 8);
  SequenceSampler none({5}, {16, 2, 1});  // 5-16+0 < -1: no window
  EXPECT_EQ(none.size(), 0u);
  EXPECT_THROW(SequenceSampler({5}, {16, 17, 1}), ipress::Error);
  EXPECT_THROW(SequenceSampler({5}, {16, 2, 16}), ipress::Error);
  EXPECT_THROW(SequenceSampler({-1}, {}), ipress::Error);
}
