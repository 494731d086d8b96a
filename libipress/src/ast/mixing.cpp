// Distractor and motor-sound tracks for training-time mixing (ast/mixing.h).
#include "ipress/ast/mixing.h"

#include <algorithm>
#include <cmath>

#include "ipress/audio/fbank.h"
#include "ipress/audio/microphone.h"
#include "ipress/audio/resample.h"
#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/data/audio_windows.h"

namespace ipress::ast {

std::vector<float> distractor_track_fbank(double seconds, double rate_hz, uint64_t seed) {
  if (!(seconds >= 3.0) || !(rate_hz > 0)) throw Error("distractor track: needs >= 3 s and a rate > 0");
  audio::MicrophoneConfig mc;
  mc.room_noise_db_min = mc.room_noise_db_max = -140;  // below the 24-bit floor: distractors only
  mc.motor_hum_gain = mc.motor_noise_gain = 0;
  mc.rub_gain = 0;
  mc.distractor_rate_hz = rate_hz;
  audio::Microphone mic(mc, audio::ClickSound{}, seed);
  std::vector<float> audio48;
  mic.synthesize_idle(seconds, audio48);
  return audio::fbank(audio::resample(audio48, mc.sample_rate_hz, 16000.0));
}

std::vector<float> motor_track_fbank(double seconds, double max_speed_mps, uint64_t seed) {
  if (!(seconds >= 3.0) || !(max_speed_mps > 0)) throw Error("motor track: needs >= 3 s and a top speed > 0");
  audio::MicrophoneConfig mc;
  mc.room_noise_db_min = mc.room_noise_db_max = -140;  // below the 24-bit floor: the motor only
  mc.rub_gain = 0;
  mc.distractor_rate_hz = 0;
  Generator g(seed);
  const double tick_s = 0.1, physics_s = 0.001, ramp_s = 0.2, mic_s = 15.0;
  std::vector<float> audio48;
  double v = 0, from = 0, to = 0, seg_start = 0, seg_end = 0;
  for (int64_t m = 0; m * mic_s < seconds; ++m) {
    audio::Microphone mic(mc, audio::ClickSound{}, g.next_u64());
    const double t0 = m * mic_s, length = std::min(mic_s, seconds - t0);
    std::vector<audio::AcousticState> states;
    for (int64_t tick = 0; (tick + 1) * tick_s <= length + 1e-9; ++tick) {
      states.clear();
      for (int64_t k = 0; k < 100; ++k) {
        const double t = tick * tick_s + k * physics_s;  // this microphone's time
        if (t0 + t >= seg_end) {                          // next segment
          from = v;
          to = g.uniform() < 1.0 / 3.0 ? 0.0 : g.uniform(0.05, 1.0) * max_speed_mps;
          seg_start = t0 + t;
          seg_end = seg_start + g.uniform(0.3, 3.0);
        }
        const double u = std::min(1.0, (t0 + t - seg_start) / ramp_s);
        v = from + u * (to - from);
        audio::AcousticState st;
        st.time_s = t;
        st.eef_velocity_mps = {0, 0, v};
        states.push_back(st);
      }
      mic.synthesize(states, {}, (tick + 1) * tick_s, audio48);
    }
  }
  return audio::fbank(audio::resample(audio48, mc.sample_rate_hz, 16000.0));
}

void mix_log_mel(float* window, int64_t frames, const std::vector<float>& track, int64_t frame0) {
  const int64_t bins = data::kWindowBins;
  if (frame0 < 0 || (frame0 + frames) * bins > static_cast<int64_t>(track.size()))
    throw Error("mix_log_mel: rows " + std::to_string(frame0) + ".." + std::to_string(frame0 + frames) +
                " outside the track of " + std::to_string(track.size() / bins) + " frames");
  const float* src = track.data() + frame0 * bins;
  for (int64_t i = 0; i < frames * bins; ++i) {
    const float a = window[i], b = src[i];
    const float hi = std::max(a, b), lo = std::min(a, b);
    window[i] = hi + std::log1p(std::exp(lo - hi));
  }
}

}  // namespace ipress::ast
