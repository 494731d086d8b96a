#pragma once
// Small episode files for the click-detector tests: synthetic episodes (unit/data_test_episode.h)
// whose microphone is quiet noise plus a sharp 3-kHz "snap" 50 ms before the press step (the step
// where button_state turns 1), with a pre-roll of preroll_samples (3 s by default).
#include <cmath>
#include <filesystem>
#include <string>

#include "ipress/data/dataset.h"
#include "ipress/runs/collect.h"
#include "unit/data_test_episode.h"

namespace testing_support {

/// 48-kHz sample index (into mic) of the snap of an episode with press step p.
inline int64_t snap_sample(int64_t preroll, int64_t p) { return preroll + p * 4800 - 2400; }

inline ipress::data::EpisodeRecord click_episode(uint64_t seed, int64_t index, int64_t preroll = 144000) {
  ipress::data::EpisodeRecord r = synthetic_episode(seed, index);
  const int64_t T = static_cast<int64_t>(r.button_state.size());
  ipress::Generator g(seed + 17);
  r.mic_preroll_samples = preroll;
  r.mic.assign(static_cast<size_t>(preroll + T * 4800), 0.0f);
  for (float& v : r.mic) v = float(std::round(g.normal(0, 0.002) * 8388608.0) / 8388608.0);
  const int64_t s0 = snap_sample(preroll, r.press_step);
  for (int64_t i = 0; i < 480; ++i)  // 10 ms decaying 3-kHz burst
    r.mic[static_cast<size_t>(s0 + i)] += float(0.6 * std::exp(-i / 60.0) * std::sin(2 * 3.14159265358979 * 3000.0 * i / 48000.0));
  return r;
}

/// Writes a dataset of n click episodes to path (valid_fraction 0.34, seed 3).
inline void write_click_dataset(const std::string& path, int64_t n, int64_t preroll = 144000, bool labels = true,
                                double valid_fraction = 0.34) {
  ipress::runs::CollectOptions o;
  o.episodes = n;
  o.out = path;
  o.seed = 3;
  o.threads = 1;
  o.valid_fraction = valid_fraction;
  o.progress = false;
  o.overwrite = true;
  ipress::runs::collect_episodes(
      o, [preroll](uint64_t seed, int64_t index, int) { return click_episode(seed, index, preroll); },
      R"({"source": "click_test"})");
  if (!labels) {
    ipress::data::h5::File f = ipress::data::h5::File::open(path, ipress::data::h5::File::Mode::ReadWrite);
    for (int64_t i = 0; i < n; ++i) f.open_group("data").open_group("demo_" + std::to_string(i)).open_group("obs").remove("button_state");
    f.close();
  }
}

struct ClickTempDir {
  std::filesystem::path path;
  explicit ClickTempDir(const std::string& tag) {
    path = std::filesystem::temp_directory_path() / ("ipress_click_" + tag + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~ClickTempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

}  // namespace testing_support
