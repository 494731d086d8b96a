// Fbank against a plain-loop reference (direct DFT, dense mel matrix, all in double) written from
// the Kaldi definition, plus closed-form properties: frame counts, a pure tone peaking in the mel
// filter whose centre is nearest its frequency, the log floor, and errors.
// Tolerance vs the plain reference: 1e-6 absolute on log values (both compute in double; the
// result is rounded to float32).
#include "ipress/audio/fbank.h"
#include "ipress/kernels/naive.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <vector>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"

namespace ipress::audio {
namespace {

constexpr double kPi = 3.14159265358979323846;

// The definition, one frame at a time, O(n_fft^2) DFT; mel weights from Fbank::mel_weights() are
// checked separately against torchaudio (golden test), so this checks framing, DC removal,
// pre-emphasis, window, power spectrum, filtering and log.
std::vector<float> fbank_naive(const std::vector<float>& x, const Fbank& fb) {
  const int len = fb.frame_length(), shift = fb.frame_shift(), n_fft = fb.fft_size(), bins = fb.num_bins();
  const int cols = n_fft / 2 + 1;
  const std::vector<float> weights = fb.mel_weights();
  const double p = fb.config().preemphasis;
  const int64_t frames = 1 + (static_cast<int64_t>(x.size()) - len) / shift;
  std::vector<float> out(frames * bins);
  for (int64_t t = 0; t < frames; ++t) {
    std::vector<double> frame(n_fft, 0.0);
    double mean = 0;
    for (int j = 0; j < len; ++j) mean += x[t * shift + j];
    mean = fb.config().remove_dc_offset ? mean / len : 0.0;
    std::vector<double> v(len);
    for (int j = 0; j < len; ++j) v[j] = x[t * shift + j] - mean;
    for (int j = 0; j < len; ++j) {
      const double w = 0.5 - 0.5 * std::cos(2 * kPi * j / (len - 1));
      frame[j] = (v[j] - p * v[std::max(0, j - 1)]) * w;
    }
    std::vector<double> cos_table(n_fft), sin_table(n_fft);  // e^{-2 pi i m / n_fft} = cos - i sin
    for (int m = 0; m < n_fft; ++m) {
      cos_table[m] = std::cos(2 * kPi * m / n_fft);
      sin_table[m] = std::sin(2 * kPi * m / n_fft);
    }
    std::vector<double> power(cols);
    for (int k = 0; k < cols; ++k) {
      double re = 0, im = 0;
      for (int j = 0; j < n_fft; ++j) {
        const int m = static_cast<int>((static_cast<int64_t>(k) * j) % n_fft);
        re += frame[j] * cos_table[m];
        im -= frame[j] * sin_table[m];
      }
      power[k] = re * re + im * im;
    }
    for (int b = 0; b < bins; ++b) {
      double e = 0;
      for (int k = 0; k < cols; ++k) e += weights[b * cols + k] * power[k];
      out[t * bins + b] = static_cast<float>(std::log(std::max(e, static_cast<double>(FLT_EPSILON))));
    }
  }
  return out;
}

double max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
  EXPECT_EQ(a.size(), b.size());
  double m = 0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) m = std::max(m, std::abs(static_cast<double>(a[i]) - b[i]));
  return m;
}

std::vector<float> noise(size_t n, uint64_t seed, double amplitude = 0.5) {
  Generator g(seed);
  std::vector<float> x(n);
  for (float& v : x) v = static_cast<float>(g.uniform(-amplitude, amplitude));
  return x;
}

TEST(AudioFbank, MatchesPlainReferenceAtAstSettings) {
  const Fbank fb;
  EXPECT_EQ(fb.frame_length(), 400);
  EXPECT_EQ(fb.frame_shift(), 160);
  EXPECT_EQ(fb.fft_size(), 512);
  // 23 frames: two full 8-frame lane groups and a partial one.
  const std::vector<float> x = noise(400 + 22 * 160 + 77, 1);
  const std::vector<float> fast = fb.compute(x);
  ASSERT_EQ(fast.size(), 23u * 128u);
  EXPECT_LT(max_abs_diff(fast, fbank_naive(x, fb)), 1e-6);
}

// A long signal's frame groups are split over the threads: every value is the one-thread one,
// bit for bit, and still the plain reference's. 3 s + a partial group: 299 frames, 38 groups.
TEST(AudioFbank, ThreadsSplitTheFramesWithoutChangingAValue) {
  const Fbank fb;
  const std::vector<float> x = noise(400 + 298 * 160 + 11, 7);
  std::vector<float> one, two;
  {
    const ThreadCountScope t(1);
    one = fb.compute(x);
  }
  {
    const ThreadCountScope t(2);
    two = fb.compute(x);
  }
  ASSERT_EQ(one.size(), 299u * 128u);
  EXPECT_EQ(one, two);
  EXPECT_LT(max_abs_diff(two, fbank_naive(x, fb)), 1e-6);
}

TEST(AudioFbank, MatchesPlainReferenceAtOtherSettings) {
  // 8 kHz, 20 ms / 7.5 ms frames (160 / 60 samples -> 256-point FFT), 40 bins, 100 Hz..3.5 kHz,
  // no DC removal, other pre-emphasis; double mel weights.
  FbankConfig c;
  c.sample_rate_hz = 8000;
  c.frame_length_ms = 20;
  c.frame_shift_ms = 7.5;
  c.num_mel_bins = 40;
  c.low_freq_hz = 100;
  c.high_freq_hz = -500;
  c.preemphasis = 0.5;
  c.remove_dc_offset = false;
  c.torchaudio_mel_rounding = false;
  const Fbank fb(c);
  EXPECT_EQ(fb.frame_length(), 160);
  EXPECT_EQ(fb.frame_shift(), 60);
  EXPECT_EQ(fb.fft_size(), 256);
  std::vector<float> x = noise(3001, 2);
  for (float& v : x) v += 0.1f;  // a DC offset that is kept
  EXPECT_LT(max_abs_diff(fb.compute(x), fbank_naive(x, fb)), 1e-6);
  // Long frames take the heap workspace path: 100 ms at 16 kHz -> 2048-point FFT.
  FbankConfig big;
  big.frame_length_ms = 100;
  const Fbank fb_big(big);
  EXPECT_EQ(fb_big.fft_size(), 2048);
  const std::vector<float> y = noise(1600 + 9 * 160, 3);
  EXPECT_LT(max_abs_diff(fb_big.compute(y), fbank_naive(y, fb_big)), 1e-6);
}

TEST(AudioFbank, FrameCountsFollowSnipEdges) {
  const Fbank fb;
  EXPECT_EQ(fb.num_frames(399), 0);
  EXPECT_EQ(fb.num_frames(400), 1);
  EXPECT_EQ(fb.num_frames(559), 1);
  EXPECT_EQ(fb.num_frames(560), 2);
  EXPECT_EQ(fb.num_frames(16000), 98);
  EXPECT_EQ(fb.num_frames(48000), 298);
  EXPECT_EQ(fb.num_frames(160000), 998);
  EXPECT_EQ(fb.compute(noise(48000, 4)).size(), 298u * 128u);
}

// The centre of Kaldi mel filter b (Hz): mel_low + (b + 1) * delta, inverted.
double filter_centre_hz(int b) {
  const double lo = 1127 * std::log(1 + 20.0 / 700), hi = 1127 * std::log(1 + 8000.0 / 700);
  const double mel = lo + (b + 1) * (hi - lo) / 129;
  return 700 * (std::exp(mel / 1127) - 1);
}

TEST(AudioFbank, PureTonePeaksInTheNearestFilter) {
  const Fbank fb;
  for (const double f : {250.0, 440.0, 1000.0, 2500.0, 6000.0}) {
    std::vector<float> x(16000);
    for (size_t i = 0; i < x.size(); ++i) x[i] = static_cast<float>(0.3 * std::sin(2 * kPi * f * i / 16000.0));
    const std::vector<float> out = fb.compute(x);
    int nearest = 0;
    for (int b = 1; b < 128; ++b) {
      if (std::abs(filter_centre_hz(b) - f) < std::abs(filter_centre_hz(nearest) - f)) nearest = b;
    }
    for (int64_t t = 0; t < fb.num_frames(16000); ++t) {
      const float* row = out.data() + t * 128;
      const int peak = static_cast<int>(std::max_element(row, row + 128) - row);
      // The peak is the nearest filter or its neighbour (the tone may sit between two centres and the
      // window's main lobe spans several FFT bins).
      EXPECT_LE(std::abs(peak - nearest), 1) << f << " Hz, frame " << t;
    }
  }
}

TEST(AudioFbank, SilenceHitsTheLogFloorAndFilterThreeIsAlwaysFloor) {
  const Fbank fb;
  const std::vector<float> silent = fb.compute(std::vector<float>(4000, 0.0f));
  for (float v : silent) EXPECT_FLOAT_EQ(v, std::log(FLT_EPSILON));  // -15.942385
  // A constant signal is silence too (DC removal).
  const std::vector<float> dc = fb.compute(std::vector<float>(4000, 0.25f));
  for (float v : dc) EXPECT_FLOAT_EQ(v, std::log(FLT_EPSILON));
  const std::vector<float> loud = fb.compute(noise(4000, 5));
  for (int64_t t = 0; t < fb.num_frames(4000); ++t) {
    EXPECT_FLOAT_EQ(loud[t * 128 + 3], std::log(FLT_EPSILON));
    EXPECT_GT(loud[t * 128 + 60], -5.0f);
  }
}

TEST(AudioFbank, ScalesAsPowerInTheLogDomain) {
  // fbank(a x) = fbank(x) + 2 ln a wherever the floor is not hit.
  const Fbank fb;
  std::vector<float> x = noise(8000, 6, 0.25);
  std::vector<float> y(x.size());
  for (size_t i = 0; i < x.size(); ++i) y[i] = 2.0f * x[i];
  const std::vector<float> fx = fb.compute(x), fy = fb.compute(y);
  for (size_t i = 0; i < fx.size(); ++i) {
    if (i % 128 == 3) continue;
    EXPECT_NEAR(fy[i], fx[i] + 2 * std::log(2.0), 2e-5);
  }
}

TEST(AudioFbank, RejectsBadInputAndConfigs) {
  const Fbank fb;
  EXPECT_THROW(fb.compute(std::vector<float>(399, 0.1f)), Error);
  std::vector<float> x = noise(1000, 7);
  x[500] = std::nanf("");
  try {
    fb.compute(x);
    FAIL() << "NaN accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("sample 500"), std::string::npos) << e.what();
  }
  x[500] = INFINITY;
  EXPECT_THROW(fb.compute(x), Error);
  FbankConfig c;
  c.num_mel_bins = 3;
  EXPECT_THROW(Fbank{c}, Error);
  c = {};
  c.low_freq_hz = 9000;
  EXPECT_THROW(Fbank{c}, Error);
  c = {};
  c.high_freq_hz = 9000;
  EXPECT_THROW(Fbank{c}, Error);
  c = {};
  c.sample_rate_hz = 0;
  EXPECT_THROW(Fbank{c}, Error);
  c = {};
  c.preemphasis = 1.5;
  EXPECT_THROW(Fbank{c}, Error);
}

}  // namespace
}  // namespace ipress::audio
