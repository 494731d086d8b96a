#pragma once
// Sample-rate conversion of mono float audio with libsoxr (linear phase, "high quality" 20-bit
// recipe: passband flat to 0.913 of the lower Nyquist, stop band from its Nyquist, single thread).
//
// Whole-signal and streaming use the same engine and give the same samples: feeding a signal to a
// Resampler in blocks of any sizes and then calling flush() yields exactly resample(signal) (the
// filter runs on a stream-aligned schedule inside soxr, independent of how the input is split).
// soxr removes its own filter delay: output sample k is the signal at time k / out_hz. A stream
// therefore lags: process() returns only the samples whose filter support has arrived (about
// delay() output samples fewer than in * out_hz / in_hz so far: 341 samples = 21 ms at 48 -> 16 kHz,
// handed over in filter-block chunks); flush() returns the tail.
// The total output length is round(n * out_hz / in_hz) for an n-sample input.
// Errors: rates not finite or <= 0, soxr failures, and use after flush() throw ipress::Error.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace ipress::audio {

/// Resamples a whole mono signal from in_hz to out_hz (a copy when the rates are equal).
std::vector<float> resample(const std::vector<float>& in, double in_hz, double out_hz);

/// Streaming resampler of one mono stream. Not copyable; movable.
class Resampler {
 public:
  Resampler(double in_hz, double out_hz);
  ~Resampler();
  Resampler(Resampler&& other) noexcept;
  Resampler& operator=(Resampler&& other) noexcept;
  Resampler(const Resampler&) = delete;
  Resampler& operator=(const Resampler&) = delete;

  /// Feeds n input samples and appends the output samples that became ready to out (possibly 0).
  void process(const float* in, size_t n, std::vector<float>& out);
  /// Convenience: returns the samples that became ready.
  std::vector<float> process(const std::vector<float>& in);
  /// Ends the stream and appends the remaining output samples. process() after flush() throws
  /// until reset() starts a new stream.
  void flush(std::vector<float>& out);
  /// Starts a new stream with the same rates (drops any pending samples).
  void reset();

  /// Current filter lag of the stream in output samples (0 when the rates are equal).
  double delay() const;
  int64_t samples_in() const { return samples_in_; }
  int64_t samples_out() const { return samples_out_; }
  double in_hz() const { return in_hz_; }
  double out_hz() const { return out_hz_; }

 private:
  void drain(const float* in, size_t n, std::vector<float>& out);

  double in_hz_ = 0, out_hz_ = 0;
  void* soxr_ = nullptr;  // soxr_t; null when the rates are equal (pass-through)
  bool flushed_ = false;
  int64_t samples_in_ = 0, samples_out_ = 0;
};

}  // namespace ipress::audio
