// The microphone's ALSA path through ALSA's own plugins: a PCM defined in an asoundrc as the
// `file` plugin reading a raw file (`infile`) over a `null` slave, so the capture code, hw-params
// negotiation and the ring buffer run unchanged while the samples come from a file this test
// wrote. The expected floats are computed here from the integers written (k / 2^23), not by the
// library. And the frame clock against synthetic read times with known latency and drift.
#include "ipress/real/alsa_mic.h"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "ipress/base/error.h"
#include "support/error_of.h"

using namespace ipress;
using namespace ipress::real;
using ipress::testing::error_of;

namespace {

constexpr int kRate = 48000;

// The 24-bit value the test file holds at frame i (channel c of 2 for the stereo file).
int32_t sample24(int64_t i, int c = 0) {
  const int32_t k = static_cast<int32_t>((i * 7919) % (1 << 23)) - (1 << 22);
  return c == 0 ? k : -k;
}

// Writes the raw files and ~/.asoundrc once for the process (ALSA reads its configuration at the
// first open, from $HOME), and returns the directory.
const std::string& alsa_setup() {
  static const std::string dir = [] {
    const std::string d = (std::filesystem::temp_directory_path() / ("ipress_alsa_" + std::to_string(getpid()))).string();
    std::filesystem::create_directories(d);
    std::ofstream mono(d + "/mono.raw", std::ios::binary), stereo(d + "/stereo.raw", std::ios::binary);
    for (int64_t i = 0; i < 3 * kRate; ++i) {
      const int32_t m = sample24(i) * 256;  // MSB-aligned in 32 bits, little-endian on this machine
      mono.write(reinterpret_cast<const char*>(&m), 4);
      const int32_t l = sample24(i, 0) * 256, r = sample24(i, 1) * 256;
      stereo.write(reinterpret_cast<const char*>(&l), 4);
      stereo.write(reinterpret_cast<const char*>(&r), 4);
    }
    std::ofstream rc(d + "/.asoundrc");
    rc << "pcm.ipress_test_mono { type file slave.pcm null file \"/dev/null\" infile \"" << d
       << "/mono.raw\" format raw }\n"
       << "pcm.ipress_test_stereo { type file slave.pcm null file \"/dev/null\" infile \"" << d
       << "/stereo.raw\" format raw }\n";
    rc.close();
    setenv("HOME", d.c_str(), 1);
    setenv("XDG_CONFIG_HOME", d.c_str(), 1);
    return d;
  }();
  return dir;
}

struct Cleanup {
  ~Cleanup() {
    std::error_code ec;
    std::filesystem::remove_all(std::filesystem::temp_directory_path() / ("ipress_alsa_" + std::to_string(getpid())), ec);
  }
} cleanup;

}  // namespace

TEST(RealAlsaMic, CapturesExactlyTheFileThroughTheFilePlugin) {
  alsa_setup();
  AlsaMicConfig c;
  c.device = "ipress_test_mono";
  c.stop_after_frames = kRate;
  c.ring_s = 2;
  AlsaMic mic(c);
  ASSERT_TRUE(mic.wait_for(kRate, 5.0)) << mic.error();
  EXPECT_TRUE(mic.finished());
  EXPECT_EQ(mic.frames(), kRate);
  std::vector<float> got;
  ASSERT_TRUE(mic.copy(0, kRate, got));
  int wrong = 0;
  for (int64_t i = 0; i < kRate; ++i)
    if (got[static_cast<size_t>(i)] != static_cast<float>(sample24(i)) / 8388608.0f) ++wrong;
  EXPECT_EQ(wrong, 0);
  // tick-sized blocks are consecutive and exact
  ASSERT_TRUE(mic.copy(4800, 9600, got));
  EXPECT_EQ(got.size(), 4800u);
  EXPECT_EQ(got.front(), static_cast<float>(sample24(4800)) / 8388608.0f);
  EXPECT_EQ(got.back(), static_cast<float>(sample24(9599)) / 8388608.0f);
  EXPECT_FALSE(mic.copy(kRate - 10, kRate + 1, got));  // not captured
  EXPECT_FALSE(mic.copy(-1, 10, got));
  EXPECT_TRUE(mic.ok());
  EXPECT_TRUE(mic.clock().ready());
}

TEST(RealAlsaMic, KeepsTheChosenChannelAndForgetsWhatTheRingOverwrote) {
  alsa_setup();
  AlsaMicConfig c;
  c.device = "ipress_test_stereo";
  c.channels = 2;
  c.channel = 1;
  c.stop_after_frames = 3 * kRate;
  c.ring_s = 1;
  AlsaMic mic(c);
  ASSERT_TRUE(mic.wait_for(3 * kRate, 5.0)) << mic.error();
  std::vector<float> got;
  EXPECT_FALSE(mic.copy(0, 100, got));  // 2 s ago: overwritten
  ASSERT_TRUE(mic.copy(2 * kRate, 3 * kRate, got));
  int wrong = 0;
  for (int64_t i = 0; i < kRate; ++i)
    if (got[static_cast<size_t>(i)] != static_cast<float>(sample24(2 * kRate + i, 1)) / 8388608.0f) ++wrong;
  EXPECT_EQ(wrong, 0);
}

TEST(RealAlsaMic, AnUnknownDeviceIsAClearError) {
  alsa_setup();
  AlsaMicConfig c;
  c.device = "ipress_no_such_pcm";
  const std::string e = error_of([&] { AlsaMic mic(c); });
  EXPECT_NE(e.find("ipress_no_such_pcm: cannot open the microphone"), std::string::npos) << e;
  c.device = "ipress_test_mono";
  c.channel = 1;
  EXPECT_NE(error_of([&] { AlsaMic mic(c); }).find("channel 1 of 1"), std::string::npos);
}

// Reads every 10 ms with 0.3..2.3 ms of latency, the card's clock 100 ppm fast: frame 0's time is
// recovered to within the smallest latency, and after 60 s the windowed estimate still maps frames
// to within 0.5 ms (a minimum over all time would be off by 100 ppm * 60 s = 6 ms).
TEST(RealAlsaMic, FrameClockFollowsLatencyAndDrift) {
  const double t0 = 1000.0, card_rate = kRate * (1 + 100e-6);
  FrameClock clock(kRate, 200);
  uint32_t lcg = 12345;
  for (int k = 1; k <= 6000; ++k) {
    lcg = lcg * 1664525u + 1013904223u;
    const double latency = 0.0003 + 0.002 * (lcg >> 8) / double(1 << 24);
    const int64_t frames = static_cast<int64_t>(k) * 480;
    clock.observe(t0 + frames / card_rate + latency, frames);
    if (k == 100) {
      EXPECT_NEAR(clock.start_s(), t0, 0.0006);
      EXPECT_NEAR(static_cast<double>(clock.frame_at(t0 + 0.5)), 0.5 * card_rate, 0.0006 * kRate);
    }
  }
  const int64_t f = 6000 * 480;
  EXPECT_NEAR(clock.time_of(f), t0 + f / card_rate, 0.0005);
  EXPECT_NEAR(level_dbfs(std::vector<float>(100, 0.5f)), 20 * std::log10(0.5), 1e-9);
  EXPECT_TRUE(std::isinf(level_dbfs(std::vector<float>(10, 0.0f))));
}
