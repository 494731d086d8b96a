// audio/microphone.h: the synthesised fingertip microphone. The click is measured the way the click
// detector will see it: resampled to 16 kHz (audio/resample.h) and cut into 25-ms Hann frames with a
// 10-ms shift (the AST fbank's framing); band energies come from a plain DFT over the click's band,
// independent of the synthesis code.
#include "ipress/audio/microphone.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numeric>

#include "ipress/audio/fbank.h"
#include "ipress/audio/resample.h"
#include "ipress/base/error.h"

using namespace ipress;
using namespace ipress::audio;

namespace {

constexpr double kRate = 48000;

// Energy in [f_lo, f_hi] of each 25-ms frame (10-ms shift) of a 16 kHz signal, in dB.
std::vector<double> band_energy_db(const std::vector<float>& x16, double f_lo, double f_hi) {
  const int len = 400, shift = 160;
  std::vector<double> out;
  std::vector<double> w(len);
  for (int j = 0; j < len; ++j) w[j] = 0.5 - 0.5 * std::cos(2 * M_PI * j / (len - 1));
  for (size_t start = 0; start + len <= x16.size(); start += shift) {
    double e = 0;
    const int k_lo = static_cast<int>(std::ceil(f_lo / 16000.0 * len));
    const int k_hi = static_cast<int>(std::floor(f_hi / 16000.0 * len));
    for (int k = k_lo; k <= k_hi; ++k) {
      double re = 0, im = 0;
      for (int j = 0; j < len; ++j) {
        const double v = w[j] * x16[start + j];
        re += v * std::cos(2 * M_PI * k * j / len);
        im -= v * std::sin(2 * M_PI * k * j / len);
      }
      e += re * re + im * im;
    }
    out.push_back(10 * std::log10(e + 1e-30));
  }
  return out;
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

std::vector<AcousticState> still_states(double t0, double t1, std::array<double, 3> v = {0, 0, 0}) {
  std::vector<AcousticState> s;
  for (int64_t k = std::llround(t0 * 1000); k < std::llround(t1 * 1000); ++k) {
    AcousticState a;
    a.time_s = k * 0.001;
    a.eef_velocity_mps = v;
    s.push_back(a);
  }
  return s;
}

audio::MicrophoneConfig quiet_room() {
  audio::MicrophoneConfig c;
  c.distractor_rate_hz = 0;  // distractors are tested separately
  return c;
}

std::vector<float> synth(const audio::MicrophoneConfig& cfg, const ClickSound& snd, uint64_t seed,
                         const std::vector<AcousticState>& states, const std::vector<AcousticEvent>& events,
                         double t_end) {
  audio::Microphone mic(cfg, snd, seed);
  std::vector<float> out;
  mic.synthesize(states, events, t_end, out);
  return out;
}

ClickSound button_sound(const std::string& name) {
  return load_click_sound(std::string(IPRESS_SOURCE_DIR) + "/datasets/buttons/" + name + ".json");
}

}  // namespace

TEST(SimMicrophone, LoadsButtonSoundsAndTheyDiffer) {
  const ClickSound tactile = button_sound("tactile_12mm");
  const ClickSound arcade = button_sound("arcade_24mm");
  ASSERT_GE(tactile.modes.size(), 3u);
  ASSERT_GE(arcade.modes.size(), 3u);
  // the arcade click is lower and louder than the tactile one
  EXPECT_LT(arcade.modes[0].freq_hz, tactile.modes[0].freq_hz);
  double sa = 0, st = 0;
  for (auto& m : arcade.modes) sa += m.amplitude;
  for (auto& m : tactile.modes) st += m.amplitude;
  EXPECT_GT(sa, st);

  EXPECT_THROW(load_click_sound("/nonexistent/button.json"), ipress::Error);
  try {
    parse_click_sound(R"({"name": "x"})", "buttons/x.json");
    FAIL() << "no sound object accepted";
  } catch (const ipress::Error& e) {
    EXPECT_NE(std::string(e.what()).find("buttons/x.json"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_click_sound("{not json", "f.json"), ipress::Error);
  EXPECT_THROW(parse_click_sound(R"({"modes": [{"freq_hz": -3, "decay_s": 0.01, "amplitude": 0.1}]})"),
               ipress::Error);
  EXPECT_THROW(audio::Microphone(quiet_room(), ClickSound{{}}, 1), ipress::Error);
  audio::MicrophoneConfig bad;
  bad.lowpass_hz = 30000;
  EXPECT_THROW(audio::Microphone(bad, tactile, 1), ipress::Error);
}

// Issue #4 item 3: the click is present at the snap time in the 16 kHz signal, by a margin of at
// least 20 dB over the noise floor (median frame) in the click's band, for both button types.
TEST(SimMicrophone, SnapClickStandsAboveNoiseFloorAt16kHz) {
  struct Case {
    const char* button;
    double f_lo, f_hi;
  };
  for (const Case& c : {Case{"tactile_12mm", 2500, 7800}, Case{"arcade_24mm", 1000, 6000}}) {
    for (uint64_t seed : {1u, 2u, 3u}) {
      const double t_snap = 1.2345;
      const auto x = synth(quiet_room(), button_sound(c.button), seed, still_states(0, 2.5),
                           {{AcousticEventKind::Snap, t_snap, 1.0}}, 2.5);
      ASSERT_EQ(x.size(), static_cast<size_t>(2.5 * kRate));
      const auto e = band_energy_db(ipress::audio::resample(x, kRate, 16000), c.f_lo, c.f_hi);
      const double floor_db = median(e);
      // frames whose 25-ms window contains the snap
      const int first = static_cast<int>(std::floor((t_snap - 0.025) / 0.01)) + 1;
      const int last = static_cast<int>(std::floor(t_snap / 0.01));
      double peak_at_snap = -1e9;
      for (int i = first; i <= last; ++i) peak_at_snap = std::max(peak_at_snap, e[i]);
      EXPECT_GT(peak_at_snap - floor_db, 20.0) << c.button << " seed " << seed;
      // and nowhere else: frames ending before the snap stay within 6 dB of the floor
      for (int i = 0; i < first; ++i) EXPECT_LT(e[i] - floor_db, 6.0) << c.button << " frame " << i;
    }
  }
}

// The same through the click detector's own front end (audio/fbank.h: AST's Kaldi fbank at 16 kHz,
// 128 mel bins, 25/10 ms frames, natural-log energies): the mean log-mel energy of the bins centred
// in the click's band rises at least 15 dB (ln(10^1.5) = 3.45 nats) over its median at the snap
// frames, and stays within 6 dB of it without a press.
TEST(SimMicrophone, SnapClickInTheFbank) {
  const ipress::audio::Fbank fb;
  auto band_mean = [&](const std::vector<float>& x48, double f_lo, double f_hi) {
    const auto x16 = ipress::audio::resample(x48, kRate, 16000);
    const auto feat = fb.compute(x16);
    const int bins = fb.num_bins();
    auto mel = [](double f) { return 1127.0 * std::log(1.0 + f / 700.0); };
    const double lo = mel(20.0), hi = mel(8000.0);
    std::vector<int> sel;
    for (int m = 0; m < bins; ++m) {
      const double c = lo + (m + 1) * (hi - lo) / (bins + 1);
      if (c >= mel(f_lo) && c <= mel(f_hi)) sel.push_back(m);
    }
    std::vector<double> out(feat.size() / bins);
    for (size_t t = 0; t < out.size(); ++t) {
      double acc = 0;
      for (int m : sel) acc += feat[t * bins + m];
      out[t] = acc / sel.size();
    }
    return out;
  };
  const double margin = std::log(std::pow(10.0, 1.5));
  const double t_snap = 1.2345;
  for (const char* button : {"tactile_12mm", "arcade_24mm"}) {
    const double f_lo = std::string(button) == "tactile_12mm" ? 2500 : 1000;
    const double f_hi = std::string(button) == "tactile_12mm" ? 7800 : 6000;
    const auto pressed = band_mean(synth(quiet_room(), button_sound(button), 21, still_states(0, 2.5),
                                         {{AcousticEventKind::Snap, t_snap, 1.0}}, 2.5), f_lo, f_hi);
    const double floor = median(pressed);
    double at_snap = -1e9;
    for (int i = static_cast<int>(std::floor((t_snap - 0.025) / 0.01)) + 1; i <= static_cast<int>(t_snap / 0.01); ++i)
      at_snap = std::max(at_snap, pressed[i]);
    EXPECT_GT(at_snap - floor, margin) << button << ": " << (at_snap - floor) * 10 / std::log(10.0) << " dB";
    const auto quiet = band_mean(synth(quiet_room(), button_sound(button), 21, still_states(0, 2.5), {}, 2.5), f_lo, f_hi);
    const double qfloor = median(quiet);
    EXPECT_LT(*std::max_element(quiet.begin() + 3, quiet.end()) - qfloor, std::log(std::pow(10.0, 0.6))) << button;
  }
}

TEST(SimMicrophone, NoClickWithoutPress) {
  // moving at a steady speed, no events: no frame of the click band rises 6 dB over the floor
  for (uint64_t seed : {4u, 5u}) {
    const auto x = synth(quiet_room(), button_sound("tactile_12mm"), seed, still_states(0, 3, {0, 0, -0.02}), {}, 3);
    const auto e = band_energy_db(ipress::audio::resample(x, kRate, 16000), 2500, 7800);
    const double floor_db = median(e);
    const double max_db = *std::max_element(e.begin() + 5, e.end());  // skip the filters' start
    EXPECT_LT(max_db - floor_db, 6.0) << "seed " << seed;
  }
}

TEST(SimMicrophone, PressesDifferAndReleaseIsSofter) {
  const ClickSound snd = button_sound("tactile_12mm");
  const std::vector<AcousticEvent> ev = {{AcousticEventKind::Snap, 0.3, 1.0},
                                         {AcousticEventKind::Snap, 0.8, 1.0},
                                         {AcousticEventKind::Release, 1.3, 1.0}};
  const auto x = synth(quiet_room(), snd, 7, still_states(0, 1.6), ev, 1.6);
  auto seg = [&](double t) { return std::vector<float>(x.begin() + std::llround(t * kRate), x.begin() + std::llround((t + 0.02) * kRate)); };
  auto energy = [](const std::vector<float>& v) { double e = 0; for (float s : v) e += double(s) * s; return e; };
  const auto a = seg(0.3), b = seg(0.8), r = seg(1.3);
  // two presses are jittered: not the same waveform
  double diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff += std::pow(double(a[i]) - b[i], 2);
  EXPECT_GT(diff, 0.05 * energy(a));
  // release gain 0.35 -> ~ -9 dB of energy; allow the jitter: between -16 and -4 dB
  const double rel_db = 10 * std::log10(energy(r) / (0.5 * (energy(a) + energy(b))));
  EXPECT_LT(rel_db, -4.0);
  EXPECT_GT(rel_db, -16.0);
}

TEST(SimMicrophone, TapScalesWithImpactSpeed) {
  const ClickSound snd = button_sound("tactile_12mm");
  auto peak_after = [&](double speed) {
    const auto x = synth(quiet_room(), snd, 9, still_states(0, 0.5), {{AcousticEventKind::ContactOnset, 0.2, speed}}, 0.5);
    float p = 0;
    for (size_t i = std::llround(0.2 * kRate); i < std::llround(0.23 * kRate); ++i) p = std::max(p, std::fabs(x[i]));
    return double(p);
  };
  const double slow = peak_after(0.02), fast = peak_after(0.2);
  // amplitude is linear in speed (same seed -> same jitter); room noise adds a little to the slow one
  EXPECT_GT(fast / slow, 6.0);
  EXPECT_LT(fast / slow, 11.0);
}

TEST(SimMicrophone, MotorFollowsSpeedAndRubbingIsAudible) {
  const ClickSound snd = button_sound("tactile_12mm");
  auto rms = [](const std::vector<float>& x, double t0, double t1) {
    double e = 0;
    const size_t a = std::llround(t0 * kRate), b = std::llround(t1 * kRate);
    for (size_t i = a; i < b; ++i) e += double(x[i]) * x[i];
    return std::sqrt(e / (b - a));
  };
  auto states = still_states(0, 1);
  for (auto& s : still_states(1, 2, {0.1, 0, 0})) states.push_back(s);
  const auto x = synth(quiet_room(), snd, 11, states, {}, 2);
  EXPECT_GT(rms(x, 1.2, 2.0) / rms(x, 0.2, 1.0), 2.0);

  auto rub = still_states(0, 2);
  for (auto& s : rub)
    if (s.time_s >= 1.0) s.contact_force_n = 2.0, s.sliding_speed_mps = 0.02;
  const auto y = synth(quiet_room(), snd, 11, rub, {}, 2);
  EXPECT_GT(rms(y, 1.2, 2.0) / rms(y, 0.2, 1.0), 1.4);
}

TEST(SimMicrophone, StreamingEqualsOneShot) {
  audio::MicrophoneConfig cfg;
  cfg.distractor_rate_hz = 2.0;  // so that distractors straddle chunk boundaries too
  const ClickSound snd = button_sound("arcade_24mm");
  std::vector<AcousticState> states;
  for (int k = 0; k < 3000; ++k) {
    AcousticState s;
    s.time_s = k * 0.001;
    s.eef_velocity_mps = {0.03 * std::sin(k * 0.003), 0.0, -0.05 * std::cos(k * 0.002)};
    if (k > 1500 && k < 2200) s.contact_force_n = 0.002 * (k - 1500), s.sliding_speed_mps = 0.004;
    s.cap_travel_m = k > 1600 ? 0.002 : 0.0;
    states.push_back(s);
  }
  const std::vector<AcousticEvent> events = {{AcousticEventKind::ContactOnset, 1.5003, 0.05},
                                             {AcousticEventKind::Snap, 1.69995, 1.0},
                                             {AcousticEventKind::BottomOut, 1.80001, 0.02},
                                             {AcousticEventKind::Release, 2.2, 1.0}};
  auto run = [&](double chunk_s) {
    audio::Microphone mic(cfg, snd, 1234);
    std::vector<float> out;
    mic.synthesize_idle(0.7, out);
    double t = 0;
    size_t si = 0;
    while (t < 3.0 - 1e-12) {
      const double t_end = std::min(3.0, t + chunk_s);
      std::vector<AcousticState> st;
      while (si < states.size() && states[si].time_s < t_end - 1e-12) st.push_back(states[si++]);
      std::vector<AcousticEvent> ev;
      for (const auto& e : events)
        if (e.time_s >= t - 1e-12 && e.time_s < t_end - 1e-12) ev.push_back(e);
      mic.synthesize(st, ev, t_end, out);
      t = t_end;
    }
    EXPECT_EQ(mic.samples_synthesized(), std::llround(3.0 * kRate));
    return out;
  };
  const auto one = run(3.0);
  ASSERT_EQ(one.size(), static_cast<size_t>(std::llround(3.7 * kRate)));
  const auto tick = run(0.1);
  const auto odd = run(0.0371);
  ASSERT_EQ(tick.size(), one.size());
  ASSERT_EQ(odd.size(), one.size());
  EXPECT_TRUE(tick == one);
  EXPECT_TRUE(odd == one);
}

TEST(SimMicrophone, DeterministicPerSeedAndQuantisedTo24Bits) {
  const ClickSound snd = button_sound("tactile_12mm");
  audio::MicrophoneConfig cfg;
  cfg.distractor_rate_hz = 1.0;
  const std::vector<AcousticEvent> ev = {{AcousticEventKind::Snap, 0.5, 1.0}};
  const auto a = synth(cfg, snd, 42, still_states(0, 1), ev, 1);
  const auto b = synth(cfg, snd, 42, still_states(0, 1), ev, 1);
  const auto c = synth(cfg, snd, 43, still_states(0, 1), ev, 1);
  EXPECT_TRUE(a == b);
  EXPECT_FALSE(a == c);
  const double scale = 8388608.0;  // 2^23
  for (float s : a) {
    ASSERT_GE(s, -1.0f);
    ASSERT_LT(s, 1.0f);
    const double k = double(s) * scale;
    ASSERT_EQ(k, std::round(k));
  }
  // a far too loud click clips to the largest 24-bit code instead of wrapping
  const auto loud = synth(cfg, snd, 42, still_states(0, 1), {{AcousticEventKind::Snap, 0.5, 100.0}}, 1);
  EXPECT_EQ(*std::max_element(loud.begin(), loud.end()), float((scale - 1) / scale));
  EXPECT_EQ(*std::min_element(loud.begin(), loud.end()), -1.0f);
}

// Issue #4 item 3: distractors (other clicks, knocks, voice-like bursts) occur at the configured
// rate and are audible.
TEST(SimMicrophone, DistractorsAtConfiguredRate) {
  audio::MicrophoneConfig cfg;
  cfg.distractor_rate_hz = 2.0;
  const ClickSound snd = button_sound("tactile_12mm");
  audio::Microphone mic(cfg, snd, 77);
  std::vector<float> x;
  const double duration = 60.0;
  mic.synthesize_idle(duration, x);
  const auto times = mic.distractor_times_s();
  // Poisson count: mean 120, sd 11; accept +-4 sd
  EXPECT_GT(times.size(), 120 - 44u);
  EXPECT_LT(times.size(), 120 + 44u);
  // each is heard: the peak within 250 ms of its onset is >= 8x (18 dB) the RMS of the quietest
  // 250-ms stretch of the recording (Gaussian room noise alone peaks at ~4.3x its RMS there)
  const size_t win = std::llround(0.25 * kRate);
  auto rms = [&](size_t a) {
    double e = 0;
    for (size_t i = a; i < a + win; ++i) e += double(x[i]) * x[i];
    return std::sqrt(e / win);
  };
  double quietest = 1e30;
  for (size_t a = 0; a + win < x.size(); a += win / 5) quietest = std::min(quietest, rms(a));
  int heard = 0;
  for (double t : times) {
    const size_t a = std::llround((t + duration) * kRate);  // times are relative to step 0 = end of the idle
    if (a + win > x.size()) continue;
    float peak = 0;
    for (size_t i = a; i < a + win; ++i) peak = std::max(peak, std::fabs(x[i]));
    if (peak > 8 * quietest) ++heard;
  }
  EXPECT_GE(heard, static_cast<int>(0.9 * (times.size() - 1)));

  // a lower rate gives proportionally fewer
  audio::MicrophoneConfig rare = cfg;
  rare.distractor_rate_hz = 0.2;
  audio::Microphone mic2(rare, snd, 77);
  std::vector<float> y;
  mic2.synthesize_idle(duration, y);
  EXPECT_LT(mic2.distractor_times_s().size(), 12u + 14u);  // mean 12, +4 sd
  audio::MicrophoneConfig none = cfg;
  none.distractor_rate_hz = 0;
  audio::Microphone mic3(none, snd, 77);
  mic3.synthesize_idle(5, y);
  EXPECT_TRUE(mic3.distractor_times_s().empty());
  EXPECT_THROW(mic.synthesize_idle(-1, y), ipress::Error);
  mic.synthesize({}, {}, 0.1, y);
  EXPECT_THROW(mic.synthesize_idle(1, y), ipress::Error);  // pre-roll after the episode started
}
