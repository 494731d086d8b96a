// `ipress spectrogram` end to end: a WAV written here (48 kHz) -> HDF5 /fbank + PNG, checked by
// reading the HDF5 back and parsing the PNG header; bad inputs exit non-zero, name the file and
// leave no output behind.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "ipress/audio/spectrogram.h"
#include "ipress/audio/wav.h"
#include "ipress/base/rng.h"
#include "ipress/data/hdf5.h"
#include "support/run_command.h"

namespace ipress {
namespace {

namespace fs = std::filesystem;
using testing::run_command;

class SpectrogramCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("ipress_spectrogram_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  testing::CommandResult run(const std::string& args) const {
    return run_command(testing::ipress_binary() + " spectrogram " + args);
  }
  // No output and no temporary file left in the directory besides the inputs.
  void expect_no_outputs() const {
    for (const auto& e : fs::directory_iterator(dir_)) {
      const std::string name = e.path().filename().string();
      EXPECT_EQ(name.find("out"), std::string::npos) << "left behind: " << name;
    }
  }
  fs::path dir_;
};

std::vector<float> mic_like(size_t n, double rate_hz) {
  Generator g(11);
  std::vector<float> x(n);
  for (size_t i = 0; i < n; ++i) {
    x[i] = static_cast<float>(0.3 * std::sin(2 * M_PI * 1000.0 * i / rate_hz) + 0.01 * g.normal());
  }
  return x;
}

std::vector<uint8_t> bytes_of(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

uint32_t be32(const std::vector<uint8_t>& b, size_t o) {
  return (uint32_t{b[o]} << 24) | (uint32_t{b[o + 1]} << 16) | (uint32_t{b[o + 2]} << 8) | b[o + 3];
}

TEST_F(SpectrogramCli, WritesReadableHdf5AndPng) {
  const std::vector<float> x = mic_like(3 * 48000, 48000.0);
  audio::write_wav(path("in.wav"), x, 48000.0);
  const auto r = run("'" + path("in.wav") + "' --out '" + path("out.h5") + "' --png '" + path("out.png") +
                     "' --target-frames 320");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("320 frames x 128 mel bins (298 computed"), std::string::npos) << r.output;

  // HDF5: /fbank 320 x 128 float32 with its attributes, equal to the in-process computation.
  const data::h5::File f = data::h5::File::open(path("out.h5"));
  const data::h5::Dataset d = f.open_dataset("fbank");
  EXPECT_EQ(d.shape(), (std::vector<uint64_t>{320, 128}));
  EXPECT_EQ(d.dtype(), data::h5::DType::F32);
  EXPECT_EQ(d.attr_string("schema"), "ipress.spectrogram");
  EXPECT_EQ(d.attr_int("schema_version"), 1);
  EXPECT_EQ(d.attr_double("sample_rate_hz"), 16000.0);
  EXPECT_EQ(d.attr_double("source_sample_rate_hz"), 48000.0);
  EXPECT_NEAR(d.attr_double("norm_mean"), -4.2677393, 1e-6);
  EXPECT_NEAR(d.attr_double("norm_std"), 4.5689974, 1e-6);
  EXPECT_EQ(d.attr_int("frames_computed"), 298);
  const std::vector<float> values = d.read<float>();
  audio::SpectrogramOptions options;
  options.target_frames = 320;
  const audio::Spectrogram expected = audio::compute_spectrogram(audio::read_wav(path("in.wav")), options, "in.wav");
  EXPECT_EQ(values, expected.values);
  // Padded frames 298..319 are zeros in the log domain: 4.2677393 / (2 * 4.5689974) after normalising.
  for (int b = 0; b < 128; ++b) EXPECT_NEAR(values[310 * 128 + b], 0.467032f, 1e-6);
  // The 1 kHz tone: in every real frame the loudest bin is a mel filter next to 1 kHz (Kaldi
  // centres: filter 43 at 984 Hz, filter 44 at 1017 Hz).
  for (int t = 0; t < 298; ++t) {
    const float* row = values.data() + t * 128;
    const int peak = static_cast<int>(std::max_element(row, row + 128) - row);
    EXPECT_TRUE(peak == 43 || peak == 44) << "frame " << t;
  }

  // PNG: signature, IHDR width = frames, height = 128 bins, 8-bit RGB.
  const std::vector<uint8_t> png = bytes_of(path("out.png"));
  ASSERT_GT(png.size(), 33u);
  const uint8_t signature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  EXPECT_EQ(std::memcmp(png.data(), signature, 8), 0);
  EXPECT_EQ(std::string(png.begin() + 12, png.begin() + 16), "IHDR");
  EXPECT_EQ(be32(png, 16), 320u);
  EXPECT_EQ(be32(png, 20), 128u);
  EXPECT_EQ(png[24], 8);  // bit depth
  EXPECT_EQ(png[25], 2);  // colour type RGB
  EXPECT_FALSE(fs::exists(path("out.h5.tmp")));
  EXPECT_FALSE(fs::exists(path("out.png.tmp")));
}

TEST_F(SpectrogramCli, CustomStatisticsAndOddRates) {
  // 44.1 kHz stereo 1.5 s: channel 0 is used; mean/std flags change the normalisation.
  std::vector<float> stereo;
  const std::vector<float> x = mic_like(66150, 44100.0);
  for (float v : x) {
    stereo.push_back(v);
    stereo.push_back(0.0f);
  }
  audio::write_wav(path("in.wav"), stereo.data(), x.size(), 2, 44100.0, audio::WavFormat::Pcm16);
  const auto r = run("'" + path("in.wav") + "' --out '" + path("out.h5") + "' --mean -6.5 --std 5.25");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const data::h5::Dataset d = data::h5::File::open(path("out.h5")).open_dataset("fbank");
  EXPECT_EQ(d.shape(), (std::vector<uint64_t>{148, 128}));  // 24000 samples at 16 kHz
  EXPECT_NEAR(d.attr_double("norm_mean"), -6.5, 1e-6);
  EXPECT_NEAR(d.attr_double("norm_std"), 5.25, 1e-6);
  // Mel filter 3 is the log floor: (-15.942385 + 6.5) / 10.5.
  EXPECT_NEAR(d.read<float>()[3], (-15.942385 + 6.5) / 10.5, 1e-5);
}

TEST_F(SpectrogramCli, BadInputsFailCleanly) {
  const std::string outs = " --out '" + path("out.h5") + "' --png '" + path("out.png") + "'";
  // Missing file.
  auto r = run("'" + path("missing.wav") + "'" + outs);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("missing.wav"), std::string::npos) << r.output;
  expect_no_outputs();
  // A text file named .wav.
  std::ofstream(path("text.wav")) << "RIFF? no, just text\n";
  r = run("'" + path("text.wav") + "'" + outs);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("text.wav"), std::string::npos) << r.output;
  expect_no_outputs();
  // 10 ms of audio.
  audio::write_wav(path("short.wav"), mic_like(480, 48000.0), 48000.0);
  r = run("'" + path("short.wav") + "'" + outs);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("short.wav"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("25 ms"), std::string::npos) << r.output;
  expect_no_outputs();
  // Empty audio.
  audio::write_wav(path("empty.wav"), std::vector<float>{}, 48000.0);
  r = run("'" + path("empty.wav") + "'" + outs);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("empty.wav"), std::string::npos) << r.output;
  expect_no_outputs();
  // NaN samples: a float WAV whose 100th sample is patched to a quiet NaN on disk.
  audio::write_wav(path("nan.wav"), mic_like(48000, 48000.0), 48000.0, audio::WavFormat::Float32);
  std::vector<uint8_t> raw = bytes_of(path("nan.wav"));
  size_t data_at = 0;
  for (size_t i = 12; i + 8 <= raw.size(); ++i) {
    if (std::memcmp(raw.data() + i, "data", 4) == 0) {
      data_at = i + 8;
      break;
    }
  }
  ASSERT_GT(data_at, 0u);
  const uint32_t nan_bits = 0x7fc00000u;
  std::memcpy(raw.data() + data_at + 4 * 100, &nan_bits, 4);
  std::ofstream(path("nan.wav"), std::ios::binary).write(reinterpret_cast<const char*>(raw.data()), raw.size());
  r = run("'" + path("nan.wav") + "'" + outs);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("nan.wav"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("NaN"), std::string::npos) << r.output;
  expect_no_outputs();
  // Nothing to write, and an output directory that does not exist.
  audio::write_wav(path("ok.wav"), mic_like(4800, 48000.0), 48000.0);
  r = run("'" + path("ok.wav") + "'");
  EXPECT_NE(r.exit_code, 0);
  r = run("'" + path("ok.wav") + "' --out '" + path("no_dir/out.h5") + "'");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("no_dir/out.h5"), std::string::npos) << r.output;
  expect_no_outputs();
}

}  // namespace
}  // namespace ipress
