// eval/live_audio: the streaming path (blocks of one control tick through the streaming resampler)
// against the offline reference: the whole signal resampled at once (audio::resample), the 3-s
// window ending `latency` before the end of the received audio cut from it, fbank + normalise.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "ipress/ast/click_detector.h"
#include "ipress/ast/features.h"
#include "ipress/audio/ast_input.h"
#include "ipress/audio/fbank.h"
#include "ipress/audio/resample.h"
#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/data/dataset.h"
#include "ipress/data/feature_cache.h"
#include "ipress/eval/live_audio.h"
#include "ipress/eval/live_audio_ast.h"
#include "unit/click_test_data.h"

using namespace ipress;

namespace {

std::vector<float> test_signal(size_t n) {
  Generator g(5);
  std::vector<float> x(n);
  for (size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / 48000.0;
    x[i] = static_cast<float>(0.3 * std::sin(2 * M_PI * (300 + 400 * t) * t) + 0.02 * g.normal());
    if (i % 9000 < 40) x[i] += 0.5f;  // clicks
  }
  return x;
}

}  // namespace

TEST(LiveAudio, MatchesTheOfflineWindowWithLatency) {
  const size_t preroll = 3 * 48000, hop = 4800, ticks = 6;
  const std::vector<float> all = test_signal(preroll + ticks * hop);
  const std::vector<float> whole16k = audio::resample(all, 48000, 16000);
  audio::Fbank fbank;

  eval::LiveAudio live;  // 50 ms latency
  live.reset(std::vector<float>(all.begin(), all.begin() + preroll));
  for (size_t t = 1; t <= ticks; ++t) {
    live.push(std::vector<float>(all.begin() + preroll + (t - 1) * hop, all.begin() + preroll + t * hop));
    EXPECT_NEAR(live.effective_latency_s(), 0.05, 1e-12) << "tick " << t;
    const int64_t end = static_cast<int64_t>((preroll + t * hop) / 3) - 800;  // 50 ms at 16 kHz
    const std::vector<float> ref(whole16k.begin() + (end - 48000), whole16k.begin() + end);
    const std::vector<float> w = live.window();
    ASSERT_EQ(w.size(), ref.size());
    double max_diff = 0;
    for (size_t k = 0; k < w.size(); ++k) max_diff = std::max(max_diff, std::abs(double(w[k]) - ref[k]));
    EXPECT_LE(max_diff, 1e-6) << "tick " << t;  // streaming soxr = whole-signal soxr (float rounding)
    std::vector<float> ref_f = fbank.compute(ref);
    audio::normalise(ref_f);
    const std::vector<float> f = live.features();
    ASSERT_EQ(f.size(), static_cast<size_t>(298 * 128));
    ASSERT_EQ(live.num_frames(), 298);
    double fd = 0;
    for (size_t k = 0; k < f.size(); ++k) fd = std::max(fd, std::abs(double(f[k]) - ref_f[k]));
    EXPECT_LE(fd, 1e-4) << "tick " << t;
  }
}

TEST(LiveAudio, ZeroLatencyIsBoundedByTheResamplerLagAndShortStreamsArePadded) {
  eval::LiveAudioConfig c;
  c.latency_s = 0;
  eval::LiveAudio live(c);
  const std::vector<float> x = test_signal(48000 * 4);
  live.reset(std::vector<float>(x.begin(), x.begin() + 48000));  // 1 s only
  const double lag = live.effective_latency_s();
  EXPECT_GT(lag, 0.0);   // soxr has not handed over its last ~21 ms yet
  EXPECT_LT(lag, 0.05);
  const std::vector<float> w = live.window();
  // the first (3 s - 1 s + lag) of the window are zeros, the rest is the signal
  size_t zeros = 0;
  while (zeros < w.size() && w[zeros] == 0.0f) ++zeros;
  EXPECT_NEAR(static_cast<double>(zeros), 32000 + lag * 16000, 2.0);

  c.latency_s = -0.01;
  EXPECT_THROW(eval::LiveAudio{c}, Error);
  c.latency_s = 0.05;
  c.window_s = 0;
  EXPECT_THROW(eval::LiveAudio{c}, Error);
  eval::LiveAudio ok;
  EXPECT_THROW(ok.push({0.0f, std::nanf("")}), Error);
}

// LiveAst: the AST on the live stream gives what the feature cache (data/feature_cache.h) stores
// for the same window. The cache's window of step t ends at step t's time; the live window at
// tick t+1 with a latency of one control period (0.1 s) ends at the same sample. Tolerance 1e-4
// absolute on embedding and logits (measured 1.5e-6 / 2e-7): the streaming and whole-episode
// resamplers agree to ~1e-6 (test above), the rest is float rounding through fbank and AST.
TEST(LiveAst, LiveFeaturesOfARecordedDemoEqualTheCachedOnes) {
  testing_support::ClickTempDir dir("liveast");
  const std::string data = dir.file("d.h5"), ck = dir.file("click.safetensors"), cache = dir.file("f.h5");
  testing_support::write_click_dataset(data, 2);
  {
    Generator g(4);
    nn::AST m(nn::ast_preset("ast-tiny", 298, 128, 1), g);
    audio::NormStats s;
    s.mean = -6.0f;
    s.std = 3.0f;
    ast::save_ast_checkpoint(ck, m, s, "click", {"pressed"}, 0, {{"click.threshold", "0.5"}});
  }
  ast::FeatureCacheOptions fo;
  fo.data = data;
  fo.ast = ck;
  fo.out = cache;
  fo.threads = 1;
  fo.quiet = true;
  ast::ensure_feature_cache(fo);
  data::FeatureCache fc(cache);
  data::DatasetReader reader(data);
  eval::LiveAst live(ck, 0.1);
  double max_e = 0, max_l = 0;
  int64_t compared = 0, state_equal = 0;
  for (const std::string& ep : reader.episodes()) {
    const data::EpisodeRecord r = reader.load(ep);
    const size_t p = static_cast<size_t>(r.mic_preroll_samples), hop = 4800;
    const int64_t T = static_cast<int64_t>(r.actions.size());
    const std::vector<float> emb = fc.embedding(ep), logits = fc.logits(ep);
    const std::vector<uint8_t> state = fc.predicted_state(ep);
    live.reset(std::vector<float>(r.mic.begin(), r.mic.begin() + static_cast<std::ptrdiff_t>(p)));
    for (int64_t t = 1; t < T; ++t) {
      live.push(std::vector<float>(r.mic.begin() + static_cast<std::ptrdiff_t>(p + (t - 1) * hop),
                                   r.mic.begin() + static_cast<std::ptrdiff_t>(p + t * hop)));
      const eval::LiveAstOutput out = live.compute();
      ASSERT_EQ(out.embedding.size(), 192u);
      ASSERT_EQ(out.logits.size(), 1u);
      for (size_t k = 0; k < 192; ++k)
        max_e = std::max(max_e, std::abs(double(out.embedding[k]) - emb[static_cast<size_t>(t - 1) * 192 + k]));
      max_l = std::max(max_l, std::abs(double(out.logits[0]) - logits[static_cast<size_t>(t - 1)]));
      state_equal += live.predicted_state(out) == float(state[static_cast<size_t>(t - 1)]);
      ++compared;
    }
  }
  EXPECT_GT(compared, 6);
  EXPECT_LE(max_e, 1e-4);
  EXPECT_LE(max_l, 1e-4);
  EXPECT_EQ(state_equal, compared);
  std::printf("live vs cached AST outputs over %lld windows: max |diff| embedding %.2e, logit %.2e\n",
              static_cast<long long>(compared), max_e, max_l);
  EXPECT_THROW(eval::LiveAst(data, 0.05), Error);  // not an AST checkpoint

  // The patch-max embedding, live and cached, of the first episode.
  eval::LiveAst live_max(ck, 0.1, nn::AstPooling::PatchMax);
  const std::string ep = reader.episodes().front();
  const data::EpisodeRecord r = reader.load(ep);
  const std::vector<float> pm = fc.embedding(ep, nn::AstPooling::PatchMax);
  const size_t p = static_cast<size_t>(r.mic_preroll_samples), hop = 4800;
  live_max.reset(std::vector<float>(r.mic.begin(), r.mic.begin() + static_cast<std::ptrdiff_t>(p)));
  double max_pm = 0;
  for (int64_t t = 1; t < static_cast<int64_t>(r.actions.size()); ++t) {
    live_max.push(std::vector<float>(r.mic.begin() + static_cast<std::ptrdiff_t>(p + (t - 1) * hop),
                                     r.mic.begin() + static_cast<std::ptrdiff_t>(p + t * hop)));
    const eval::LiveAstOutput out = live_max.compute();
    for (size_t k = 0; k < 192; ++k)
      max_pm = std::max(max_pm, std::abs(double(out.embedding[k]) - pm[static_cast<size_t>(t - 1) * 192 + k]));
    // the logits alone (the last layer for the summary tokens) are the same bits as with every token
    const eval::LiveAstOutput logits_only = live_max.compute(false);
    EXPECT_TRUE(logits_only.embedding.empty());
    EXPECT_EQ(logits_only.logits, out.logits);
  }
  EXPECT_LE(max_pm, 1e-4);
}
