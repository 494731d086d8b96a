// Resampler tests on its own terms: tone frequency/amplitude/phase kept within 0.1 dB, a tone above
// the new Nyquist attenuated >= 60 dB, and block-wise streaming bit-identical to whole-signal use.
#include "ipress/audio/resample.h"

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <cstdio>
#include <vector>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"

namespace ipress::audio {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::vector<float> tone(double freq_hz, double amplitude, double rate_hz, size_t n) {
  std::vector<float> x(n);
  for (size_t i = 0; i < n; ++i) x[i] = static_cast<float>(amplitude * std::sin(2 * kPi * freq_hz * i / rate_hz));
  return x;
}

// Complex amplitude of the component at freq_hz over samples [begin, end): a sine A sin(wt + phi)
// gives A e^{i(phi - pi/2)} when the span holds an integer number of periods.
std::complex<double> demodulate(const std::vector<float>& x, double freq_hz, double rate_hz, size_t begin,
                                size_t end) {
  std::complex<double> acc = 0;
  for (size_t i = begin; i < end; ++i) acc += static_cast<double>(x[i]) * std::polar(1.0, -2 * kPi * freq_hz * i / rate_hz);
  return 2.0 * acc / static_cast<double>(end - begin);
}

double rms(const std::vector<float>& x, size_t begin, size_t end) {
  double s = 0;
  for (size_t i = begin; i < end; ++i) s += static_cast<double>(x[i]) * x[i];
  return std::sqrt(s / static_cast<double>(end - begin));
}

TEST(AudioResample, OneKilohertzToneKeepsFrequencyAmplitudeAndPhase) {
  const double amplitude = 0.5;
  const std::vector<float> in = tone(1000.0, amplitude, 48000.0, 48000);  // 1 s
  const std::vector<float> out = resample(in, 48000.0, 16000.0);
  ASSERT_EQ(out.size(), 16000u);
  // Skip 1000 samples at each end (filter edge effects); 14000 samples = 875 whole periods.
  const size_t b = 1000, e = 15000, half = (b + e) / 2;
  const std::complex<double> whole = demodulate(out, 1000.0, 16000.0, b, e);
  const double gain_db = 20 * std::log10(std::abs(whole) / amplitude);
  EXPECT_LT(std::abs(gain_db), 0.1) << "gain " << gain_db << " dB";
  std::printf("1 kHz tone 48 -> 16 kHz: gain %.5f dB\n", gain_db);
  // Frequency: the phase drift between the two halves, demodulated at exactly 1 kHz.
  const std::complex<double> first = demodulate(out, 1000.0, 16000.0, b, half);
  const std::complex<double> second = demodulate(out, 1000.0, 16000.0, half, e);
  const double drift_rad = std::arg(second / first);
  const double freq_error_hz = drift_rad / (2 * kPi * (half - b) / 16000.0);
  EXPECT_LT(std::abs(freq_error_hz), 1e-3) << "frequency error " << freq_error_hz << " Hz";
  // Phase: soxr removes its filter delay, so output sample k is the tone at time k / 16 kHz
  // (sin has phase -pi/2 in this convention). 1e-3 rad is 0.01 output samples at 1 kHz.
  EXPECT_NEAR(std::arg(whole), -kPi / 2, 1e-3);
  // Purity: what is left after removing the fitted tone is far below it (>= 80 dB down).
  std::vector<float> residual(out.size());
  for (size_t i = 0; i < out.size(); ++i) {
    residual[i] = static_cast<float>(out[i] - std::real(whole * std::polar(1.0, 2 * kPi * 1000.0 * i / 16000.0)));
  }
  EXPECT_LT(20 * std::log10(rms(residual, b, e) / (amplitude / std::sqrt(2.0))), -80.0);
}

TEST(AudioResample, ToneAboveNewNyquistIsAttenuatedBy60Db) {
  const double amplitude = 0.5;
  const std::vector<float> in = tone(10000.0, amplitude, 48000.0, 48000);
  const std::vector<float> out = resample(in, 48000.0, 16000.0);
  ASSERT_EQ(out.size(), 16000u);
  // Everything that comes through (the alias would be at 6 kHz), relative to the input tone's RMS.
  const double level_db = 20 * std::log10(rms(out, 1000, 15000) / (amplitude / std::sqrt(2.0)));
  EXPECT_LT(level_db, -60.0) << "10 kHz tone leaks at " << level_db << " dB";
  std::printf("10 kHz tone 48 -> 16 kHz: output at %.1f dB\n", level_db);
  const double alias_db = 20 * std::log10(std::abs(demodulate(out, 6000.0, 16000.0, 1000, 15000)) / amplitude);
  EXPECT_LT(alias_db, -60.0);
}

TEST(AudioResample, OutputLengthIsRoundedRatio) {
  for (const auto& [in_hz, out_hz, n] : std::vector<std::tuple<double, double, size_t>>{
           {48000, 16000, 48000}, {48000, 16000, 48001}, {48000, 16000, 48002}, {44100, 16000, 44100},
           {44100, 16000, 12345}, {8000, 16000, 999}, {22050, 16000, 7}}) {
    const std::vector<float> out = resample(std::vector<float>(n, 0.1f), in_hz, out_hz);
    EXPECT_EQ(out.size(), static_cast<size_t>(std::llround(n * out_hz / in_hz))) << in_hz << " -> " << out_hz << ", n " << n;
  }
}

// Feeds x to a Resampler in blocks whose sizes come from sizes (cycled) and returns all output.
std::vector<float> stream(const std::vector<float>& x, double in_hz, double out_hz, const std::vector<size_t>& sizes) {
  Resampler r(in_hz, out_hz);
  std::vector<float> out;
  size_t pos = 0, k = 0;
  while (pos < x.size()) {
    const size_t n = std::min(sizes[k++ % sizes.size()], x.size() - pos);
    r.process(x.data() + pos, n, out);
    pos += n;
    // Never ahead of the input: the stream returns only samples whose time has been fed (soxr
    // hands them over in filter-block chunks, so the per-call count varies).
    EXPECT_LE(static_cast<double>(out.size()), std::ceil(pos * out_hz / in_hz));
  }
  r.flush(out);
  EXPECT_EQ(r.samples_in(), static_cast<int64_t>(x.size()));
  EXPECT_EQ(r.samples_out(), static_cast<int64_t>(out.size()));
  return out;
}

TEST(AudioResample, StreamingInBlocksEqualsWholeSignal) {
  Generator g(7);
  std::vector<float> x(3 * 48000 + 123);
  for (float& v : x) v = static_cast<float>(g.uniform(-0.5, 0.5));
  const std::vector<float> whole = resample(x, 48000.0, 16000.0);
  // The evaluation loop's 100 ms blocks, odd sizes, and random sizes including 1 and 0.
  EXPECT_EQ(stream(x, 48000.0, 16000.0, {4800}), whole);
  EXPECT_EQ(stream(x, 48000.0, 16000.0, {1, 2, 3, 997, 4801, 0, 65536}), whole);
  std::vector<size_t> random_sizes;
  for (int i = 0; i < 64; ++i) random_sizes.push_back(static_cast<size_t>(g.uniform_int(3000)));
  EXPECT_EQ(stream(x, 48000.0, 16000.0, random_sizes), whole);
  // A non-integer ratio too.
  const std::vector<float> whole_44k = resample(x, 44100.0, 16000.0);
  EXPECT_EQ(stream(x, 44100.0, 16000.0, {4410}), whole_44k);
  EXPECT_EQ(stream(x, 44100.0, 16000.0, random_sizes), whole_44k);
}

TEST(AudioResample, PerBlockOutputLagsByTheFilterDelay) {
  // With 100 ms blocks at 48 kHz each block brings 1600 output samples of time; the stream returns
  // them minus the (constant) filter lag, which flush() hands over at the end.
  const std::vector<float> x = tone(440.0, 0.3, 48000.0, 48000);
  Resampler r(48000.0, 16000.0);
  std::vector<float> out;
  for (size_t pos = 0; pos < x.size(); pos += 4800) {
    r.process(x.data() + pos, 4800, out);
    EXPECT_LE(out.size(), (pos + 4800) / 3);
  }
  const size_t before_flush = out.size();
  std::printf("stream lag before flush: %zu output samples (soxr delay %.2f)\n", 16000 - before_flush, r.delay());
  EXPECT_GT(before_flush, 16000u - 1600u);  // the lag is well under one block
  r.flush(out);
  EXPECT_EQ(out.size(), 16000u);
  EXPECT_THROW(r.process(x.data(), 10, out), Error);
  r.reset();
  std::vector<float> again;
  r.process(x.data(), x.size(), again);
  r.flush(again);
  EXPECT_EQ(again, out);  // reset starts a fresh identical stream
}

TEST(AudioResample, EqualRatesCopyAndBadRatesThrow) {
  const std::vector<float> x = tone(440.0, 0.3, 16000.0, 1000);
  EXPECT_EQ(resample(x, 16000.0, 16000.0), x);
  EXPECT_THROW(resample(x, 0.0, 16000.0), Error);
  EXPECT_THROW(resample(x, 48000.0, -1.0), Error);
  EXPECT_THROW(resample(x, std::nan(""), 16000.0), Error);
  EXPECT_TRUE(resample({}, 48000.0, 16000.0).empty());
}

}  // namespace
}  // namespace ipress::audio
