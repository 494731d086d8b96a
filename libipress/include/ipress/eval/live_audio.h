#pragma once
// The live audio path of a learned policy in closed loop: the microphone's per-tick blocks go
// through the streaming resampler (48 -> 16 kHz, audio/resample.h), the last window_s seconds at
// 16 kHz are kept, and features() returns the AST input of the window that ENDS latency_s before
// the end of the audio received so far: Kaldi fbank (audio/fbank.h) then audio::normalise, i.e.
// the same frames x bins array data/audio_windows.h computes offline for a window ending at
// (received - latency). The streaming resampler itself lags by a little (about 21 ms at 48 -> 16
// kHz, handed over in filter blocks); when the requested latency is shorter than what has come out
// of it, the window ends at the last available sample and effective_latency_s() says by how much it
// lags. Windows reaching before the start of the stream are zero-padded at the front.
// Deterministic: the result depends only on the samples fed (not on block sizes or threads).
// Errors (ipress::Error): bad rates, window or latency (negative / not finite), NaN input.
#include <cstdint>
#include <vector>

#include "ipress/audio/ast_input.h"
#include "ipress/audio/fbank.h"
#include "ipress/audio/resample.h"

namespace ipress::eval {

struct LiveAudioConfig {
  double mic_rate_hz = 48000.0;
  double window_s = 3.0;      // 48000 samples at 16 kHz -> 298 frames of 128 bins
  double latency_s = 0.05;    // the pipeline's latency (the paper: up to 50 ms)
  audio::FbankConfig fbank;   // sample_rate_hz is the target rate (16 kHz)
  audio::NormStats norm;      // AST's normalisation (AudioSet statistics by default)
};

class LiveAudio {
 public:
  explicit LiveAudio(const LiveAudioConfig& config = {});
  /// Starts a new stream (e.g. with the episode's pre-roll, Observation::mic at reset).
  void reset(const std::vector<float>& preroll = {});
  /// Appends one control tick's mic samples (Observation::mic after a step).
  void push(const std::vector<float>& block);
  /// The 16-kHz window (window_samples() floats) that the policy may see now.
  std::vector<float> window() const;
  /// fbank + normalise of window(): num_frames() x num_bins() row-major.
  std::vector<float> features() const;

  int64_t window_samples() const { return window_samples_; }
  int64_t num_frames() const;
  int num_bins() const { return fbank_.num_bins(); }
  /// Seconds between the end of the audio received and the end of window().
  double effective_latency_s() const;
  int64_t samples_received() const { return resampler_.samples_in(); }

 private:
  int64_t window_end() const;  // 16-kHz stream index one past the window's last sample

  LiveAudioConfig config_;
  audio::Resampler resampler_;
  audio::Fbank fbank_;
  int64_t window_samples_ = 0, latency_samples_ = 0;
  std::vector<float> buffer_;  // resampled samples [base_, base_ + size)
  int64_t base_ = 0;
};

/// The effective latency a policy sees on a stream fed `preroll_samples` at reset and then
/// `block_samples` per control tick (LiveAudio's own arithmetic on the real path; it depends on the
/// sample counts only): its mean and maximum over `ticks` ticks after the first. Errors: those of
/// LiveAudio, non-positive block or ticks.
struct EffectiveLatency {
  double mean_s = 0, max_s = 0;
};
EffectiveLatency measure_effective_latency(const LiveAudioConfig& config, int64_t preroll_samples,
                                           int64_t block_samples, int ticks = 100);

}  // namespace ipress::eval
