// compute_spectrogram / render_spectrogram: the 48 kHz path (resample + fbank) agrees with the same
// signal synthesised at 16 kHz, the picture's orientation (time on x, low frequencies at the
// bottom), and input errors naming the source.
#include "ipress/audio/spectrogram.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "ipress/base/error.h"

namespace ipress::audio {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Two tones and a slow chirp, evaluated at any rate (band-limited well below 8 kHz).
Audio tones(double rate_hz, double seconds) {
  Audio a;
  a.sample_rate_hz = rate_hz;
  const size_t n = static_cast<size_t>(std::llround(seconds * rate_hz));
  a.samples.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const double t = i / rate_hz;
    a.samples[i] = static_cast<float>(0.2 * std::sin(2 * kPi * 300 * t) + 0.1 * std::sin(2 * kPi * 2000 * t) +
                                      0.05 * std::sin(2 * kPi * (500 * t + 400 * t * t)));
  }
  return a;
}

TEST(AudioSpectrogram, MicRatePathMatchesNativeRate) {
  const Spectrogram at48 = compute_spectrogram(tones(48000, 3.0), {}, "48k");
  const Spectrogram at16 = compute_spectrogram(tones(16000, 3.0), {}, "16k");
  ASSERT_EQ(at48.frames, 298);
  ASSERT_EQ(at16.frames, 298);
  EXPECT_EQ(at48.source_sample_rate_hz, 48000.0);
  // Values within 40 dB of their frame's peak (the rest is the resampler's -120 dB stop band and
  // window leakage), away from the first/last 3 frames (filter start-up at the signal edges).
  // Normalised units: 1e-4 is 9e-4 in ln power, i.e. 0.004 dB (measured: ~5e-7).
  const double ln_40db = 4 * std::log(10.0) / (2 * 4.5689974);
  double worst = 0;
  for (int t = 3; t < 295; ++t) {
    const float* a = at48.values.data() + t * 128;
    const float* b = at16.values.data() + t * 128;
    const float peak = *std::max_element(b, b + 128);
    for (int k = 0; k < 128; ++k) {
      if (b[k] > peak - ln_40db) worst = std::max(worst, std::abs(static_cast<double>(a[k]) - b[k]));
    }
  }
  EXPECT_LT(worst, 1e-4);
  std::printf("48 kHz path vs native 16 kHz: max |diff| %.3g (normalised units) within 40 dB of the peak\n", worst);
}

TEST(AudioSpectrogram, TargetFramesPadsAndStatsAreRecorded) {
  SpectrogramOptions o;
  o.target_frames = 1024;
  o.stats = {-6.6268077f, 5.358466f};  // ESC-50
  const Spectrogram s = compute_spectrogram(tones(16000, 1.0), o, "esc");
  EXPECT_EQ(s.frames, 1024);
  EXPECT_EQ(s.frames_computed, 98);
  EXPECT_FLOAT_EQ(s.values[500 * 128 + 7], 6.6268077f / (2 * 5.358466f));
}

TEST(AudioSpectrogram, PictureHasTimeOnXAndLowFrequenciesAtTheBottom) {
  // 1 s at 250 Hz then 1 s at 4 kHz.
  Audio a;
  a.sample_rate_hz = 16000;
  for (int i = 0; i < 32000; ++i) {
    const double f = i < 16000 ? 250.0 : 4000.0;
    a.samples.push_back(static_cast<float>(0.3 * std::sin(2 * kPi * f * i / 16000.0)));
  }
  const Spectrogram s = compute_spectrogram(a, {}, "two tones");
  const RgbImage img = render_spectrogram(s);
  ASSERT_EQ(img.width, s.frames);
  ASSERT_EQ(img.height, 128);
  ASSERT_EQ(img.rgb.size(), static_cast<size_t>(img.width) * img.height * 3);
  auto brightest_row = [&](int x) {
    int best = 0, best_sum = -1;
    for (int y = 0; y < img.height; ++y) {
      const uint8_t* p = img.rgb.data() + (static_cast<size_t>(y) * img.width + x) * 3;
      const int sum = p[0] + p[1] + p[2];  // viridis rises in lightness from dark purple to yellow
      if (sum > best_sum) best_sum = sum, best = y;
    }
    return best;
  };
  // Column 40 (0.4 s, 250 Hz): near the bottom; column 150 (1.5 s, 4 kHz): in the upper half.
  const int low = brightest_row(40), high = brightest_row(150);
  EXPECT_GT(low, 100) << low;
  EXPECT_LT(high, 40) << high;
  // The picture's maximum is viridis's yellow end (253, 231, 37) and its minimum the dark purple
  // end (68, 1, 84).
  int max_sum = -1, min_sum = 1000;
  size_t max_at = 0, min_at = 0;
  for (size_t i = 0; i < img.rgb.size(); i += 3) {
    const int sum = img.rgb[i] + img.rgb[i + 1] + img.rgb[i + 2];
    if (sum > max_sum) max_sum = sum, max_at = i;
    if (sum < min_sum) min_sum = sum, min_at = i;
  }
  EXPECT_GT(img.rgb[max_at], 240);
  EXPECT_GT(img.rgb[max_at + 1], 220);
  EXPECT_LT(img.rgb[max_at + 2], 60);
  EXPECT_LT(img.rgb[min_at + 1], 10);
  EXPECT_GT(img.rgb[min_at + 2], 70);
}

TEST(AudioSpectrogram, BadAudioNamesTheSource) {
  auto message = [](const Audio& a) {
    try {
      compute_spectrogram(a, {}, "mic.wav");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  Audio empty;
  empty.sample_rate_hz = 48000;
  EXPECT_NE(message(empty).find("mic.wav: no audio"), std::string::npos) << message(empty);
  Audio short_audio = tones(48000, 0.024);
  EXPECT_NE(message(short_audio).find("25 ms"), std::string::npos) << message(short_audio);
  EXPECT_NO_THROW(compute_spectrogram(tones(48000, 0.025), {}, "ok"));
  Audio nan_audio = tones(48000, 0.5);
  nan_audio.samples[1234] = std::nanf("");
  EXPECT_NE(message(nan_audio).find("mic.wav: sample 1234 is NaN"), std::string::npos) << message(nan_audio);
  Audio inf_audio = tones(48000, 0.5);
  inf_audio.samples[7] = -INFINITY;
  EXPECT_NE(message(inf_audio).find("infinite"), std::string::npos) << message(inf_audio);
}

}  // namespace
}  // namespace ipress::audio
