#pragma once
// Kaldi log-mel filterbank features exactly as AST computes them with
// torchaudio.compliance.kaldi.fbank(wave, htk_compat=True, sample_frequency=16000,
// use_energy=False, window_type='hanning', num_mel_bins=128, dither=0.0, frame_shift=10).
//
// Per frame i (samples [shift*i, shift*i + length), snip_edges: m = 1 + (n - length) / shift
// frames): subtract the frame mean, pre-emphasise y[j] = x[j] - p*x[max(0, j-1)], multiply by the
// symmetric Hann window 0.5 - 0.5 cos(2 pi j / (length - 1)), zero-pad to the next power of two,
// power spectrum |FFT|^2, Kaldi mel bank (mel = 1127 ln(1 + f/700), triangles between low_freq_hz
// and high_freq_hz, peak 1, no normalisation), ln(max(E, FLT_EPSILON)).
// The arithmetic after framing is in double precision. With double mel weights the result equals
// torchaudio's code run entirely in float64, after rounding to float32; with the default
// (torchaudio's float32 mel weights) it is within 1e-4 of torchaudio's float32 output on values
// within 50 dB of each frame's peak (torchaudio's own float32 FFT strays up to ~2e-2 below that).
// Fixed (as in AST): window 'hanning', snip_edges, dither 0, no energy column, no VTLN.
// Input: mono float samples in [-1, 1) at sample_rate_hz. Output: frames x num_mel_bins,
// row-major, row = time, column = mel bin (0 = lowest).
// Errors (ipress::Error): a config torchaudio rejects, fewer samples than one frame, NaN/inf input.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace ipress::audio {

struct FbankConfig {
  double sample_rate_hz = 16000.0;
  double frame_length_ms = 25.0;  // 400 samples at 16 kHz
  double frame_shift_ms = 10.0;   // 160 samples at 16 kHz
  int num_mel_bins = 128;
  double low_freq_hz = 20.0;
  double high_freq_hz = 0.0;  // <= 0: offset from Nyquist (0 = Nyquist), as Kaldi
  double preemphasis = 0.97;
  bool remove_dc_offset = true;
  // Mel triangle weights evaluated in float32 like torchaudio's get_mel_banks (default: closest to
  // the features AST was trained on; float32 rounding moves weights by up to ~1e-5) or in double
  // (the exact Kaldi formula).
  bool torchaudio_mel_rounding = true;
};

/// A configured filterbank: window, sparse mel weights and FFT twiddles are computed once.
/// compute() is const and thread-safe; the result does not depend on any thread count.
class Fbank {
 public:
  explicit Fbank(const FbankConfig& config = {});

  /// Number of frames for n samples (0 when n < frame_length()).
  int64_t num_frames(int64_t num_samples) const;
  /// Features of n samples: num_frames(n) x num_bins(), row-major.
  std::vector<float> compute(const float* samples, size_t n) const;
  std::vector<float> compute(const std::vector<float>& samples) const { return compute(samples.data(), samples.size()); }
  /// As compute() but writes into out, which must hold num_frames(n) * num_bins() floats.
  void compute_into(const float* samples, size_t n, float* out) const;

  int num_bins() const { return config_.num_mel_bins; }
  int frame_length() const { return frame_length_; }  // samples
  int frame_shift() const { return frame_shift_; }    // samples
  int fft_size() const { return fft_size_; }
  const FbankConfig& config() const { return config_; }
  /// Dense mel weight matrix, num_bins() x (fft_size()/2 + 1) row-major (for tests and plots).
  std::vector<float> mel_weights() const;

 private:
  void compute_group(const float* samples, int64_t first_frame, int count, float* out) const;

  FbankConfig config_;
  int frame_length_ = 0, frame_shift_ = 0, fft_size_ = 0;
  std::vector<double> window_;                 // frame_length_
  std::vector<int> bit_reverse_;               // fft_size_/2
  std::vector<double> twiddle_re_, twiddle_im_;  // e^{-2 pi i k / (fft_size_/2)}, k < fft_size_/4
  std::vector<double> real_tw_re_, real_tw_im_;  // e^{-2 pi i k / fft_size_}, k < fft_size_/2
  std::vector<int> mel_begin_, mel_end_;       // FFT-bin range of each mel filter
  std::vector<int> mel_offset_;                // start of each filter's weights in mel_values_
  std::vector<double> mel_values_;
};

/// One-shot convenience: Fbank(config).compute(samples).
std::vector<float> fbank(const std::vector<float>& samples, const FbankConfig& config = {});

}  // namespace ipress::audio
