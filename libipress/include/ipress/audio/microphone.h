#pragma once
// Fingertip microphone of the simulated cell (ICS-43434 stand-in): mono 48 kHz, 24-bit, synthesised
// from the physics state. Sources: coloured room noise (per-episode level), motor sound following
// |end-effector velocity| (harmonic hum + band-passed noise, level and pitch follow the speed), a
// contact tap scaled by impact speed, a modal click at the snap (damped sinusoids, jittered per
// press), a softer click at release, a bottom-out knock, rubbing (band-passed noise ~ sliding speed x
// contact force) and distractors (foreign clicks, knocks, voice-like formant bursts) as a Poisson
// process. Then the mic response (2nd-order high-pass + low-pass) and 24-bit quantisation to
// k / 2^23 in [-1, 1).
//
// Time: sample n of the episode stream is at n / sample_rate_hz seconds from step 0. synthesize()
// appends the samples with time in [end of the previous call, t_end_s), so after a call with t_end_s
// the stream holds round(t_end_s * rate) samples. All randomness is drawn in sample/event order from
// generators seeded by the constructor's seed, so chunking the calls (e.g. per control tick) gives
// exactly the samples of one call with everything. States apply from their time_s on (zero-order
// hold, smoothed ~5 ms); an event starts at its own (sub-sample) time; an event earlier than samples
// already produced just loses its beginning.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace ipress::audio {

/// Acoustic state of the cell at one physics step (1 kHz), filled by the cell.
struct AcousticState {
  double time_s = 0;                         // simulated time of this physics step
  std::array<double, 3> eef_velocity_mps{};  // commanded/measured end-effector velocity (motor sound)
  double contact_force_n = 0;                // fingertip normal contact force (cap or panel), >= 0
  double sliding_speed_mps = 0;              // tangential fingertip speed while in contact (rubbing)
  double cap_travel_m = 0;                   // button cap travel (0 = rest, + = pressed in)
};

enum class AcousticEventKind { ContactOnset, Snap, Release, BottomOut };

struct AcousticEvent {
  AcousticEventKind kind;
  double time_s;
  double strength;  // ContactOnset/BottomOut: impact speed [m/s]; Snap/Release: 1.0 nominal
};

/// One damped sinusoid: a * exp(-t / decay_s) * sin(2 pi f t + phase).
struct ClickMode {
  double freq_hz = 4000;
  double decay_s = 0.004;
  double amplitude = 0.1;  // peak, full scale = 1
};

/// A button type's sounds: the "sound" object of datasets/buttons/<name>.json, e.g.
///   "sound": {"modes": [{"freq_hz": 4200, "decay_s": 0.004, "amplitude": 0.12}, ...],
///             "freq_jitter": 0.03, "decay_jitter": 0.15, "amp_jitter": 0.2,
///             "release_gain": 0.35, "tap_gain": 0.6, "bottom_out_gain": 0.3, "click_noise": 0.15}
/// Every key but "modes" is optional (defaults below). Jitters are relative standard deviations,
/// drawn afresh for every press.
struct ClickSound {
  std::vector<ClickMode> modes = {{3300, 0.0035, 0.10}, {4700, 0.0030, 0.08},
                                  {6100, 0.0025, 0.06}, {7300, 0.0020, 0.04}};
  double freq_jitter = 0.03;
  double decay_jitter = 0.15;
  double amp_jitter = 0.2;
  double release_gain = 0.35;    // release click amplitude relative to the snap click
  double tap_gain = 0.6;         // tap peak per (m/s) of impact speed
  double bottom_out_gain = 0.3;  // bottom-out knock peak per (m/s) of impact speed
  double click_noise = 0.15;     // broadband noise burst in the click, relative to the first mode
};

/// Reads the "sound" object of a button type file. Throws ipress::Error naming the file if it cannot
/// be read, is not JSON, has no "sound" object, or has an invalid mode (freq outside (0, 24 kHz),
/// non-positive decay, negative amplitude).
ClickSound load_click_sound(const std::string& button_json_path);
/// Same, from JSON text (of the whole button file or of the "sound" object); source names it in errors.
ClickSound parse_click_sound(const std::string& json_text, const std::string& source = "<json>");

/// Room, motor, distractors and mic response. Levels are linear full-scale peaks/RMS (1 = 0 dBFS).
/// Per-episode randomisation (room level, motor pitch) is drawn from the seed within the ranges.
struct MicrophoneConfig {
  double sample_rate_hz = 48000;
  int bits = 24;
  // room noise: RMS drawn uniformly in dB between the two levels; colour = mix of white and
  // low-passed (~400 Hz corner) noise
  double room_noise_db_min = -66;
  double room_noise_db_max = -56;
  double room_lowpass_hz = 400;
  // motor: hum at base + slope*|v| Hz with 4 harmonics, plus band-passed noise; level grows as
  // min(|v| / motor_full_speed_mps, 1)
  double motor_base_hz = 90;
  double motor_hz_per_mps = 600;
  double motor_pitch_jitter = 0.1;  // relative, per episode
  double motor_full_speed_mps = 0.1;
  double motor_hum_gain = 0.004;
  double motor_noise_gain = 0.002;
  double motor_noise_center_hz = 1500;
  // rubbing: band-passed noise, RMS = rub_gain * sliding speed [m/s] * contact force [N]
  double rub_gain = 0.1;
  double rub_center_hz = 3000;
  // distractors: Poisson process (events per second), kinds drawn uniformly: click / knock / voice
  double distractor_rate_hz = 0.05;
  double distractor_gain = 0.08;  // typical peak (x 0.3..1.5 per distractor)
  // mic response
  double highpass_hz = 50;
  double lowpass_hz = 20000;
};

class Microphone {
 public:
  /// Throws ipress::Error on an invalid config (rate <= 0, bits outside [8, 32], cut-offs outside
  /// (0, rate/2), negative gains or rate) or a ClickSound without modes.
  Microphone(const MicrophoneConfig& config, const ClickSound& sound, uint64_t seed);
  ~Microphone();
  Microphone(Microphone&&) noexcept;
  Microphone& operator=(Microphone&&) noexcept;

  /// Room noise (+ distractors) only, for the pre-roll before step 0: appends
  /// round(duration_s * rate) samples. Must come before the first synthesize() (else ipress::Error).
  void synthesize_idle(double duration_s, std::vector<float>& out);
  /// Appends the samples with time in [previous t_end, t_end_s) given the physics states (ascending
  /// time, typically the 100 of one 100-ms control tick) and the events (any order) in that interval.
  /// Throws ipress::Error if t_end_s is not finite.
  void synthesize(const std::vector<AcousticState>& states, const std::vector<AcousticEvent>& events,
                  double t_end_s, std::vector<float>& out);

  /// Episode samples produced so far by synthesize() (not counting the pre-roll).
  int64_t samples_synthesized() const;
  /// Distractor onsets (seconds from step 0; negative = in the pre-roll) started so far, for tests.
  std::vector<double> distractor_times_s() const;
  /// The room noise RMS drawn for this episode (linear full scale).
  double room_noise_rms() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ipress::audio
