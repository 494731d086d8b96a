// data/audio_windows.h: windows equal the fbank of the window's own resampled samples (both the
// sliced and the per-window path), the snap lands in the last frames at the press step, labels
// equal button_state, normalisation, and the error messages.
#include "ipress/data/audio_windows.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <numeric>

#include "ipress/audio/fbank.h"
#include "ipress/audio/resample.h"
#include "ipress/base/error.h"
#include "unit/click_test_data.h"

using namespace ipress;
using namespace ipress::data;
using testing_support::ClickTempDir;

namespace {

// Reference: resample the whole mic (48 -> 16 kHz), take samples [P/3 + 1600 t - 48000, +48000),
// Kaldi fbank of those samples.
std::vector<float> reference_window(const data::EpisodeRecord& r, int64_t t) {
  std::vector<float> y = audio::resample(r.mic, 48000.0, 16000.0);
  const int64_t s = r.mic_preroll_samples / 3 + 1600 * t - 48000;
  std::vector<float> w(y.begin() + s, y.begin() + s + 48000);
  return audio::fbank(w);
}

float frame_energy(const std::vector<float>& win, int frame) {
  float e = 0;
  for (int b = 0; b < kWindowBins; ++b) e += std::exp(win[static_cast<size_t>(frame * kWindowBins + b)]);
  return e;
}

void check_against_reference(int64_t preroll, bool expect_aligned) {
  ClickTempDir dir("windows");
  const std::string path = dir.file("d.h5");
  testing_support::write_click_dataset(path, 3, preroll);
  DatasetReader reader(path);
  AudioWindows w(reader, {});
  ASSERT_EQ(w.num_episodes(), 3);
  for (int64_t e = 0; e < 3; ++e) {
    const data::EpisodeRecord r = reader.load(reader.episodes()[static_cast<size_t>(e)]);
    EXPECT_EQ(w.episode(e).aligned, expect_aligned);
    for (int64_t t : {int64_t(0), int64_t(r.press_step), static_cast<int64_t>(r.button_state.size()) - 1}) {
      std::vector<float> got(kWindowFrames * kWindowBins);
      w.raw_window(e, t, got.data());
      const std::vector<float> ref = reference_window(r, t);
      ASSERT_EQ(ref.size(), got.size());
      // Same samples, same per-frame arithmetic: exact equality.
      for (size_t i = 0; i < ref.size(); ++i) ASSERT_EQ(got[i], ref[i]) << "episode " << e << " step " << t << " value " << i;
    }
  }
}

}  // namespace

TEST(AudioWindows, SlicedWindowsEqualTheFbankOfTheWindowSamples) { check_against_reference(144000, true); }

TEST(AudioWindows, UnalignedPrerollFallsBackToPerWindowFbank) {
  // 16-kHz start 48010: not on the 160-sample frame grid.
  check_against_reference(144030, false);
}

TEST(AudioWindows, SnapIsInTheLastFramesAtThePressStepAndLabelsAreButtonState) {
  ClickTempDir dir("snap");
  const std::string path = dir.file("d.h5");
  testing_support::write_click_dataset(path, 4);
  DatasetReader reader(path);
  AudioWindows w(reader, {});
  int64_t flat = 0;
  for (int64_t e = 0; e < w.num_episodes(); ++e) {
    const data::EpisodeRecord r = reader.load(w.episode(e).name);
    ASSERT_EQ(w.episode(e).labels, r.button_state);
    EXPECT_EQ(w.episode(e).press_step, r.press_step);
    for (int64_t t = 0; t < static_cast<int64_t>(r.button_state.size()); ++t, ++flat) {
      EXPECT_EQ(w.label(e, t), r.button_state[static_cast<size_t>(t)]);
      EXPECT_EQ(w.locate(flat), std::make_pair(e, t));
    }
    std::vector<float> win(kWindowFrames * kWindowBins), prev(win.size());
    w.raw_window(e, r.press_step, win.data());
    w.raw_window(e, r.press_step - 1, prev.data());
    std::vector<float> energy(kWindowFrames), energy_prev(kWindowFrames);
    for (int f = 0; f < kWindowFrames; ++f) { energy[f] = frame_energy(win, f); energy_prev[f] = frame_energy(prev, f); }
    // The snap is 50 ms before the window's end: frames 293..295 of 298 (frame i covers
    // [10 i, 10 i + 25) ms; the snap at 2950 ms lies in frames 293-295).
    const int loudest = static_cast<int>(std::max_element(energy.begin(), energy.end()) - energy.begin());
    EXPECT_GE(loudest, kWindowFrames - 6) << "episode " << e;
    const float quiet_median = [&] { std::vector<float> v(energy.begin(), energy.begin() + 200); std::nth_element(v.begin(), v.begin() + 100, v.end()); return v[100]; }();
    EXPECT_GT(energy[static_cast<size_t>(loudest)], 100 * quiet_median);
    // One step earlier the snap has not happened: no frame is that loud.
    EXPECT_LT(*std::max_element(energy_prev.begin(), energy_prev.end()), 0.01f * energy[static_cast<size_t>(loudest)]);
  }
  EXPECT_EQ(flat, w.size());
  EXPECT_THROW(w.locate(w.size()), Error);
}

TEST(AudioWindows, NormStatsAndNormalisedWindows) {
  ClickTempDir dir("norm");
  const std::string path = dir.file("d.h5");
  testing_support::write_click_dataset(path, 2);
  DatasetReader reader(path);
  AudioWindows w(reader, {"demo_1"});
  const audio::NormStats s = w.norm_stats();
  // Reference: mean/std over the fbank rows of the episode's span (each frame once).
  const EpisodeAudio& ep = w.episode(0);
  double sum = 0, sum2 = 0;
  for (float v : ep.fbank) { sum += v; sum2 += double(v) * v; }
  const double n = double(ep.fbank.size()), mean = sum / n;
  EXPECT_NEAR(s.mean, mean, 1e-4 * std::abs(mean));
  EXPECT_NEAR(s.std, std::sqrt((sum2 - n * mean * mean) / (n - 1)), 1e-3);
  std::vector<float> raw(kWindowFrames * kWindowBins), norm(raw.size());
  w.raw_window(0, 1, raw.data());
  w.window(0, 1, norm.data(), s);
  for (size_t i = 0; i < raw.size(); i += 997) EXPECT_NEAR(norm[i], (raw[i] - s.mean) / (2 * s.std), 1e-5);
}

TEST(AudioWindows, Errors) {
  ClickTempDir dir("errors");
  const std::string nolabels = dir.file("nolabels.h5"), novalid = dir.file("novalid.h5"), shortpre = dir.file("short.h5");
  testing_support::write_click_dataset(nolabels, 2, 144000, /*labels=*/false);
  DatasetReader r1(nolabels);
  try {
    AudioWindows w(r1, {});
    FAIL() << "no error for a dataset without button_state";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("button_state"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(nolabels), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(AudioWindows(r1, {}, /*require_labels=*/false));
  EXPECT_THROW(AudioWindows(r1, {"demo_9"}, false), Error);

  testing_support::write_click_dataset(novalid, 2, 144000, true, /*valid_fraction=*/0.0);
  DatasetReader r2(novalid);
  try {
    split_episodes(r2, "valid");
    FAIL() << "no error for an empty validation split";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("valid"), std::string::npos) << e.what();
  }
  EXPECT_EQ(split_episodes(r2, "train").size(), 2u);

  testing_support::write_click_dataset(shortpre, 1, 9600);
  DatasetReader r3(shortpre);
  EXPECT_THROW(AudioWindows(r3, {}), Error);
}
