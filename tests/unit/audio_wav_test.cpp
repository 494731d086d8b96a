// WAV read/write: exact round trips at 16/24-bit/float, the on-disk integers checked byte by byte
// (independent of libsndfile's reader), channel 0 of multichannel files, and errors naming the file.
#include "ipress/audio/wav.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "ipress/base/error.h"

namespace ipress::audio {
namespace {

namespace fs = std::filesystem;

class AudioWav : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("ipress_audio_wav_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

std::vector<uint8_t> bytes_of(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

TEST_F(AudioWav, Pcm24RoundTripsMicSamplesExactly) {
  std::vector<float> x;
  for (int k = -8388608; k < 8388608; k += 4099) x.push_back(static_cast<float>(k) / 8388608.0f);
  x.push_back(8388607.0f / 8388608.0f);
  write_wav(path("a.wav"), x, 48000.0);
  const Audio a = read_wav(path("a.wav"));
  EXPECT_EQ(a.sample_rate_hz, 48000.0);
  EXPECT_EQ(a.source_channels, 1);
  EXPECT_EQ(a.samples, x);
  EXPECT_FALSE(fs::exists(path("a.wav.tmp")));
}

TEST_F(AudioWav, Pcm16StoresRoundedIntegersAndClips) {
  const std::vector<float> x = {0.0f, 0.5f, -0.5f, 1.0f, -1.0f, 1.0f / 32768.0f, 0.4f / 32768.0f, 2.0f};
  write_wav(path("b.wav"), x, 16000.0, WavFormat::Pcm16);
  // Canonical 44-byte header from libsndfile for 16-bit mono PCM, then int16 little-endian data.
  const std::vector<uint8_t> raw = bytes_of(path("b.wav"));
  ASSERT_GE(raw.size(), 44u + 2 * x.size());
  EXPECT_EQ(std::string(raw.begin(), raw.begin() + 4), "RIFF");
  EXPECT_EQ(std::string(raw.begin() + 8, raw.begin() + 12), "WAVE");
  auto u16 = [&](size_t o) { return static_cast<int>(raw[o] | (raw[o + 1] << 8)); };
  auto u32 = [&](size_t o) { return static_cast<uint32_t>(u16(o) | (u16(o + 2) << 16)); };
  EXPECT_EQ(u16(20), 1);        // PCM
  EXPECT_EQ(u16(22), 1);        // channels
  EXPECT_EQ(u32(24), 16000u);   // rate
  EXPECT_EQ(u16(34), 16);       // bits
  EXPECT_EQ(std::string(raw.begin() + 36, raw.begin() + 40), "data");
  const std::vector<int> expected = {0, 16384, -16384, 32767, -32768, 1, 0, 32767};
  for (size_t i = 0; i < x.size(); ++i) {
    EXPECT_EQ(static_cast<int16_t>(u16(44 + 2 * i)), expected[i]) << i;
  }
  // Reading scales by 1 / 32768 (torchaudio.load's convention).
  const Audio a = read_wav(path("b.wav"));
  ASSERT_EQ(a.samples.size(), x.size());
  for (size_t i = 0; i < x.size(); ++i) EXPECT_EQ(a.samples[i], expected[i] / 32768.0f) << i;
}

TEST_F(AudioWav, FloatRoundTripsAndMultichannelGivesChannelZero) {
  std::vector<float> interleaved;
  for (int i = 0; i < 1000; ++i) {
    interleaved.push_back(std::sin(0.01f * i) * 0.7f);  // channel 0
    interleaved.push_back(0.25f);                       // channel 1
    interleaved.push_back(-0.125f);                     // channel 2
  }
  write_wav(path("c.wav"), interleaved.data(), 1000, 3, 44100.0, WavFormat::Float32);
  const Audio a = read_wav(path("c.wav"));
  EXPECT_EQ(a.sample_rate_hz, 44100.0);
  EXPECT_EQ(a.source_channels, 3);
  ASSERT_EQ(a.samples.size(), 1000u);
  for (int i = 0; i < 1000; ++i) EXPECT_EQ(a.samples[i], interleaved[3 * i]);
  // An empty file is valid (zero frames).
  write_wav(path("empty.wav"), std::vector<float>{}, 16000.0);
  EXPECT_TRUE(read_wav(path("empty.wav")).samples.empty());
}

TEST_F(AudioWav, ErrorsNameTheFileAndLeaveNothingBehind) {
  try {
    read_wav(path("missing.wav"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing.wav"), std::string::npos) << e.what();
  }
  std::ofstream(path("text.wav")) << "this is not audio\n";
  try {
    read_wav(path("text.wav"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("text.wav"), std::string::npos) << e.what();
  }
  std::vector<float> x(100, 0.1f);
  x[7] = std::nanf("");
  EXPECT_THROW(write_wav(path("nan.wav"), x, 16000.0), Error);
  EXPECT_FALSE(fs::exists(path("nan.wav")));
  EXPECT_FALSE(fs::exists(path("nan.wav.tmp")));
  EXPECT_THROW(write_wav(path("rate.wav"), std::vector<float>(10), 0.0), Error);
  EXPECT_THROW(write_wav(path("rate.wav"), std::vector<float>(10), 44100.5), Error);
  EXPECT_THROW(write_wav(path("no_dir/x.wav"), std::vector<float>(10), 16000.0), Error);
}

}  // namespace
}  // namespace ipress::audio
