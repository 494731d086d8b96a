// diffusion/sampler.h against DP's SequenceSampler: window starts s in [-(To-1), L-T+Ta-1]
// (counts L - T + Ta + To - 1 per episode), replicate padding at both ends, other horizons.
#include <gtest/gtest.h>

#include "ipress/base/error.h"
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

TEST(Sampler, PadAfterCoversTheEpisodeEnd) {
  // T 16, To 2, Ta 1: DP's pad_after = 0 puts the newest observation at most at L-15.
  const HorizonOptions h{16, 2, 1};
  SequenceSampler dp({20}, h);
  EXPECT_EQ(dp.pad_after(), 0);
  EXPECT_EQ(dp.window(dp.size() - 1).start + h.n_obs_steps - 1, 20 - 15);
  // pad_after = T - To: starts -1 .. L-2, so every step 0..L-1 is the newest observation of a window.
  SequenceSampler all({20}, h, 14);
  ASSERT_EQ(all.size(), size_t(20 - 16 + 14 + 1 + 1));
  std::vector<int> newest(20, 0);
  for (size_t i = 0; i < all.size(); ++i) ++newest.at(size_t(all.step(i, h.n_obs_steps - 1)));
  for (int c : newest) EXPECT_EQ(c, 1);
  // the last window: observations L-2, L-1, then the last step replicated for every action past the end
  const size_t last = all.size() - 1;
  EXPECT_EQ(all.step(last, 0), 18);
  EXPECT_EQ(all.step(last, 1), 19);
  for (int64_t k = 2; k < 16; ++k) EXPECT_EQ(all.step(last, k), 19);
  // an episode shorter than the horizon still gets windows when padding allows it
  SequenceSampler short_ep({5}, h, 14);
  EXPECT_EQ(short_ep.size(), size_t(5 - 16 + 14 + 1 + 1));
  EXPECT_THROW(SequenceSampler({20}, h, 15), ipress::Error);  // observations past the end
}
