// `ipress export`: the mp4 reopens with OpenCV with one frame per step at 10 fps, and the wav holds
// exactly the episode's mic samples after the pre-roll (24-bit, so bit-exact), at 48 kHz.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "ipress/audio/wav.h"
#include "ipress/data/dataset.h"
#include "ipress/data/export.h"
#include "support/run_command.h"
#include "support/temp_dir.h"
#include "unit/data_test_episode.h"

namespace fs = std::filesystem;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;
using namespace ipress::data;

namespace {

using ipress::testing::TempDir;

// Episodes with 48x64 frames (mp4v wants sizes that are multiples of 8 or so).
ipress::data::EpisodeRecord episode(uint64_t seed, int64_t index) {
  auto r = testing_support::synthetic_episode(seed, index);
  const size_t T = r.actions.size();
  r.image_height = 48;
  r.image_width = 64;
  r.wrist_rgb.assign(T * 48 * 64 * 3, 0);
  for (size_t t = 0; t < T; ++t)
    for (size_t i = 0; i < 48 * 64 * 3; ++i) r.wrist_rgb[t * 48 * 64 * 3 + i] = uint8_t((i / 3 + 40 * t) % 256);
  return r;
}

}  // namespace

TEST(ExportCli, WritesPlayableVideoAndExactWav) {
  TempDir dir;
  const std::string path = dir.file("d.h5");
  ipress::data::EpisodeRecord rec1;
  {
    h5::File f = h5::File::create(path);
    h5::Group data = f.create_group("data");
    for (int i = 0; i < 2; ++i) {
      const auto rec = episode(50 + i, i + 2);
      if (i == 1) rec1 = rec;
      write_episode(data, episode_name(EpisodeKind::Demos, i), rec);
    }
    finish_dataset(f, DatasetInfo{}, {"demo_0"}, {"demo_1"});
  }
  auto r = run_command(ipress_binary() + " export --episode 1 " + path + " --video " + dir.file("e.mp4") + " --wav " +
                       dir.file("e.wav"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const VideoProbe v = probe_video(dir.file("e.mp4"));
  EXPECT_EQ(v.frames, static_cast<int64_t>(rec1.actions.size()));
  EXPECT_EQ(v.width, 64);
  EXPECT_EQ(v.height, 48);
  EXPECT_NEAR(v.fps, 10.0, 1e-6);
  const ipress::audio::Audio a = ipress::audio::read_wav(dir.file("e.wav"));
  EXPECT_EQ(a.sample_rate_hz, 48000.0);
  ASSERT_EQ(a.samples.size(), rec1.mic.size() - static_cast<size_t>(rec1.mic_preroll_samples));
  EXPECT_TRUE(std::equal(a.samples.begin(), a.samples.end(), rec1.mic.begin() + rec1.mic_preroll_samples));
  EXPECT_FALSE(fs::exists(dir.file("e.tmp.mp4")));
  EXPECT_FALSE(fs::exists(dir.file("e.wav.tmp")));

  r = run_command(ipress_binary() + " export --episode 1 --with-preroll " + path + " --wav " + dir.file("p.wav"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ipress::audio::read_wav(dir.file("p.wav")).samples.size(), rec1.mic.size());

  r = run_command(ipress_binary() + " export --episode 7 " + path + " --wav " + dir.file("x.wav"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("no episode demo_7"), std::string::npos) << r.output;
  r = run_command(ipress_binary() + " export --episode 0 " + path);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("nothing to do"), std::string::npos) << r.output;
  r = run_command(ipress_binary() + " export --episode 0 " + path + " --video /nonexistent_dir_ipress/e.mp4");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("e.mp4"), std::string::npos) << r.output;
}
