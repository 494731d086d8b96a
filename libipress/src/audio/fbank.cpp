#include "ipress/audio/fbank.h"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

#include "ipress/base/error.h"
#include "ipress/base/threads.h"

namespace ipress::audio {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Frames are processed kLanes at a time in structure-of-arrays layout (buffer[bin * kLanes + lane]),
// so every FFT butterfly is a short loop over lanes that the compiler turns into vector code.
constexpr int kLanes = 8;

std::string describe(const FbankConfig& c) {
  return "fbank(sample_rate_hz=" + std::to_string(c.sample_rate_hz) + ", frame_length_ms=" +
         std::to_string(c.frame_length_ms) + ", frame_shift_ms=" + std::to_string(c.frame_shift_ms) +
         ", num_mel_bins=" + std::to_string(c.num_mel_bins) + ", low_freq_hz=" + std::to_string(c.low_freq_hz) +
         ", high_freq_hz=" + std::to_string(c.high_freq_hz) + ")";
}

// ln(max(x, FLT_EPSILON)) for kLanes values, branch-free so the loop vectorises: x = 2^e m with
// m in [sqrt(1/2), sqrt(2)), ln m = 2 atanh(s), s = (m - 1) / (m + 1), |s| <= 0.1716, by its odd
// series to s^13 (truncation < 2e-11 absolute, far below the float32 result's rounding).
void log_floor_lanes(const double* in, float* out) {
#pragma omp simd
  for (int l = 0; l < kLanes; ++l) {
    const double x = std::max(in[l], static_cast<double>(FLT_EPSILON));  // >= FLT_EPSILON: normal
    uint64_t bits;
    std::memcpy(&bits, &x, sizeof bits);
    int64_t e = static_cast<int64_t>(bits >> 52) - 1023;
    const uint64_t mbits = (bits & 0x000FFFFFFFFFFFFFull) | 0x3FF0000000000000ull;
    double m;
    std::memcpy(&m, &mbits, sizeof m);
    const bool big = m > 1.4142135623730951;
    m = big ? 0.5 * m : m;
    e += big ? 1 : 0;
    const double s = (m - 1.0) / (m + 1.0), z = s * s;
    const double series =
        2.0 + z * (2.0 / 3 + z * (2.0 / 5 + z * (2.0 / 7 + z * (2.0 / 9 + z * (2.0 / 11 + z * (2.0 / 13))))));
    out[l] = static_cast<float>(static_cast<double>(e) * 0.6931471805599453 + s * series);
  }
}

double mel_scale(double freq_hz) { return 1127.0 * std::log(1.0 + freq_hz / 700.0); }

// Dense num_bins x num_fft_bins triangles, with torchaudio's formulas evaluated in type T:
// mel_k = 1127 ln(1 + (width * k) / 700); left/center/right = mel_low + (b, b+1, b+2) * delta;
// w = max(0, min((mel_k - left) / (center - left), (right - mel_k) / (right - center))).
// Each operation rounds separately (no fused multiply-add), like torch's element-wise kernels.
template <typename T>
T rounded(T x) {
  volatile T r = x;
  return r;
}

template <typename T>
std::vector<double> mel_bank(int num_bins, int num_fft_bins, double fft_bin_width, double mel_low, double mel_delta) {
  std::vector<T> bin_mel(num_fft_bins);
  for (int k = 0; k < num_fft_bins; ++k) {
    const T freq = rounded(static_cast<T>(fft_bin_width) * static_cast<T>(k));
    const T ln = rounded(std::log(rounded(static_cast<T>(1.0) + rounded(freq / static_cast<T>(700.0)))));
    bin_mel[k] = rounded(static_cast<T>(1127.0) * ln);
  }
  const T low = static_cast<T>(mel_low), delta = static_cast<T>(mel_delta);
  std::vector<double> dense(static_cast<size_t>(num_bins) * num_fft_bins, 0.0);
  for (int b = 0; b < num_bins; ++b) {
    const T left = rounded(low + rounded(static_cast<T>(b) * delta));
    const T center = rounded(low + rounded(static_cast<T>(b + 1) * delta));
    const T right = rounded(low + rounded(static_cast<T>(b + 2) * delta));
    for (int k = 0; k < num_fft_bins; ++k) {
      const T up = rounded(bin_mel[k] - left) / rounded(center - left);
      const T down = rounded(right - bin_mel[k]) / rounded(right - center);
      dense[static_cast<size_t>(b) * num_fft_bins + k] = static_cast<double>(std::max(T(0), std::min(up, down)));
    }
  }
  return dense;
}

}  // namespace

Fbank::Fbank(const FbankConfig& config) : config_(config) {
  const FbankConfig& c = config_;
  if (!(c.sample_rate_hz > 0) || !(c.frame_length_ms > 0) || !(c.frame_shift_ms > 0)) {
    throw Error(describe(c) + ": sample rate, frame length and shift must be > 0");
  }
  // torchaudio: int(sample_frequency * ms * 0.001), i.e. truncation of the same double product.
  frame_length_ = static_cast<int>(c.sample_rate_hz * c.frame_length_ms * 0.001);
  frame_shift_ = static_cast<int>(c.sample_rate_hz * c.frame_shift_ms * 0.001);
  if (frame_length_ < 2 || frame_shift_ < 1) {
    throw Error(describe(c) + ": frame of " + std::to_string(frame_length_) + " samples and shift of " +
                std::to_string(frame_shift_) + " samples is too short");
  }
  if (c.num_mel_bins <= 3) throw Error(describe(c) + ": needs at least 4 mel bins");
  if (!(c.preemphasis >= 0.0 && c.preemphasis <= 1.0)) throw Error(describe(c) + ": preemphasis must be in [0, 1]");
  fft_size_ = 4;
  while (fft_size_ < frame_length_) fft_size_ *= 2;
  const double nyquist = 0.5 * c.sample_rate_hz;
  const double high = c.high_freq_hz <= 0.0 ? c.high_freq_hz + nyquist : c.high_freq_hz;
  if (!(c.low_freq_hz >= 0.0 && c.low_freq_hz < nyquist && high > 0.0 && high <= nyquist && c.low_freq_hz < high)) {
    throw Error(describe(c) + ": need 0 <= low_freq < high_freq <= Nyquist (" + std::to_string(nyquist) + " Hz)");
  }

  // Symmetric Hann window ("hanning" in Kaldi/torchaudio, torch.hann_window(periodic=False)).
  window_.resize(frame_length_);
  for (int j = 0; j < frame_length_; ++j) window_[j] = 0.5 - 0.5 * std::cos(2.0 * kPi * j / (frame_length_ - 1));

  // Real FFT of fft_size_ points as a complex FFT of half = fft_size_/2 points (even samples in the
  // real part, odd in the imaginary part) followed by the split step.
  const int half = fft_size_ / 2;
  int bits = 0;
  while ((1 << bits) < half) ++bits;
  bit_reverse_.resize(half);
  for (int i = 0; i < half; ++i) {
    int r = 0;
    for (int b = 0; b < bits; ++b) r |= ((i >> b) & 1) << (bits - 1 - b);
    bit_reverse_[i] = r;
  }
  twiddle_re_.resize(std::max(1, half / 2));
  twiddle_im_.resize(twiddle_re_.size());
  for (size_t k = 0; k < twiddle_re_.size(); ++k) {
    twiddle_re_[k] = std::cos(2.0 * kPi * k / half);
    twiddle_im_[k] = -std::sin(2.0 * kPi * k / half);
  }
  real_tw_re_.resize(half);
  real_tw_im_.resize(half);
  for (int k = 0; k < half; ++k) {
    real_tw_re_[k] = std::cos(2.0 * kPi * k / fft_size_);
    real_tw_im_[k] = -std::sin(2.0 * kPi * k / fft_size_);
  }

  // Mel weights. The scalars mel_low/high/delta are double as in torchaudio's get_mel_banks; the
  // per-bin arithmetic is float32 like torchaudio's tensors (torchaudio_mel_rounding) or double.
  const double mel_low = mel_scale(c.low_freq_hz), mel_high = mel_scale(high);
  const double mel_delta = (mel_high - mel_low) / (c.num_mel_bins + 1);
  const std::vector<double> dense = c.torchaudio_mel_rounding
                                        ? mel_bank<float>(c.num_mel_bins, half, c.sample_rate_hz / fft_size_, mel_low, mel_delta)
                                        : mel_bank<double>(c.num_mel_bins, half, c.sample_rate_hz / fft_size_, mel_low, mel_delta);
  mel_begin_.assign(c.num_mel_bins, 0);
  mel_end_.assign(c.num_mel_bins, 0);
  mel_offset_.resize(c.num_mel_bins);
  for (int b = 0; b < c.num_mel_bins; ++b) {
    const double* row = dense.data() + static_cast<size_t>(b) * half;
    int begin = 0;
    while (begin < half && row[begin] == 0.0) ++begin;
    int end = half;
    while (end > begin && row[end - 1] == 0.0) --end;
    // A triangle's support is one contiguous range; an empty range means the filter covers no FFT
    // bin (its output is the log floor).
    mel_begin_[b] = begin < end ? begin : 0;
    mel_end_[b] = begin < end ? end : 0;
    mel_offset_[b] = static_cast<int>(mel_values_.size());
    mel_values_.insert(mel_values_.end(), row + mel_begin_[b], row + mel_end_[b]);
  }
}

int64_t Fbank::num_frames(int64_t num_samples) const {
  if (num_samples < frame_length_) return 0;
  return 1 + (num_samples - frame_length_) / frame_shift_;
}

std::vector<float> Fbank::mel_weights() const {
  const int cols = fft_size_ / 2 + 1;
  std::vector<float> dense(static_cast<size_t>(num_bins()) * cols, 0.0f);
  for (int b = 0; b < num_bins(); ++b) {
    for (int k = mel_begin_[b]; k < mel_end_[b]; ++k) {
      dense[static_cast<size_t>(b) * cols + k] = static_cast<float>(mel_values_[mel_offset_[b] + k - mel_begin_[b]]);
    }
  }
  return dense;
}

std::vector<float> Fbank::compute(const float* samples, size_t n) const {
  std::vector<float> out(static_cast<size_t>(num_frames(static_cast<int64_t>(n))) * num_bins());
  compute_into(samples, n, out.data());
  return out;
}

void Fbank::compute_into(const float* samples, size_t n, float* out) const {
  const int64_t frames = num_frames(static_cast<int64_t>(n));
  if (frames == 0) {
    throw Error("fbank: " + std::to_string(n) + " samples is shorter than one frame of " +
                std::to_string(frame_length_) + " samples (" + std::to_string(config_.frame_length_ms) + " ms)");
  }
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(samples[i])) {
      throw Error("fbank: sample " + std::to_string(i) + " of " + std::to_string(n) + " is not finite (" +
                  std::to_string(samples[i]) + ")");
    }
  }
  // Groups of kLanes frames are independent, so the threads' split does not change a value. A
  // 3-s window is 38 groups (0.5 ms on one core); below 16 groups a thread's wake-up costs more
  // than it saves.
  const int64_t groups = (frames + kLanes - 1) / kLanes;
#pragma omp parallel for schedule(static) num_threads(num_threads()) if (groups >= 16)
  for (int64_t gi = 0; gi < groups; ++gi) {
    const int64_t f = gi * kLanes;
    compute_group(samples, f, static_cast<int>(std::min<int64_t>(kLanes, frames - f)), out);
  }
}

// Frames [first, first + count), count <= kLanes, written to out rows first.. .
void Fbank::compute_group(const float* samples, int64_t first, int count, float* out) const {
  const int half = fft_size_ / 2;
  // Workspace on the stack for the default 512-point FFT; heap for larger frames.
  constexpr int kStackBins = 256, kStackFrame = 512;
  alignas(64) double stack_re[kStackBins * kLanes], stack_im[kStackBins * kLanes], stack_pw[kStackBins * kLanes];
  alignas(64) double stack_frame[kStackFrame];
  std::vector<double> heap;
  double *re = stack_re, *im = stack_im, *pw = stack_pw, *y = stack_frame;
  if (half > kStackBins || frame_length_ > kStackFrame) {
    heap.resize(static_cast<size_t>(3) * half * kLanes + frame_length_);
    re = heap.data();
    im = re + static_cast<size_t>(half) * kLanes;
    pw = im + static_cast<size_t>(half) * kLanes;
    y = pw + static_cast<size_t>(half) * kLanes;
  }
  std::fill(re, re + static_cast<size_t>(half) * kLanes, 0.0);
  std::fill(im, im + static_cast<size_t>(half) * kLanes, 0.0);

  // 1. Framing, DC removal, pre-emphasis, window; even samples to the real part and odd samples
  //    to the imaginary part of the half-size complex input, natural order.
  const double p = config_.preemphasis;
  const double* __restrict win = window_.data();
  for (int l = 0; l < count; ++l) {
    const float* __restrict x = samples + (first + l) * frame_shift_;
    double mean = 0.0;
    if (config_.remove_dc_offset) {
#pragma omp simd reduction(+ : mean)
      for (int j = 0; j < frame_length_; ++j) mean += x[j];
      mean /= frame_length_;
    }
    y[0] = (1.0 - p) * (x[0] - mean) * win[0];
#pragma omp simd
    for (int j = 1; j < frame_length_; ++j) y[j] = ((x[j] - mean) - p * (x[j - 1] - mean)) * win[j];
    for (int j = 0; j + 1 < frame_length_; j += 2) {
      re[static_cast<size_t>(j / 2) * kLanes + l] = y[j];
      im[static_cast<size_t>(j / 2) * kLanes + l] = y[j + 1];
    }
    if (frame_length_ & 1) re[static_cast<size_t>(frame_length_ / 2) * kLanes + l] = y[frame_length_ - 1];
  }

  // 2. Iterative radix-2 decimation-in-frequency FFT of `half` points, all lanes at once; the
  //    result is in bit-reversed order (read through bit_reverse_ below).
  for (int m = half; m >= 2; m /= 2) {
    const int h = m / 2, step = half / m;
    for (int start = 0; start < half; start += m) {
      for (int j = 0; j < h; ++j) {
        const double wr = twiddle_re_[j * step], wi = twiddle_im_[j * step];
        double* __restrict ar = re + static_cast<size_t>(start + j) * kLanes;
        double* __restrict ai = im + static_cast<size_t>(start + j) * kLanes;
        double* __restrict br = re + static_cast<size_t>(start + j + h) * kLanes;
        double* __restrict bi = im + static_cast<size_t>(start + j + h) * kLanes;
        if (j == 0) {  // twiddle 1
#pragma omp simd
          for (int l = 0; l < kLanes; ++l) {
            const double dr = ar[l] - br[l], di = ai[l] - bi[l];
            ar[l] += br[l];
            ai[l] += bi[l];
            br[l] = dr;
            bi[l] = di;
          }
          continue;
        }
#pragma omp simd
        for (int l = 0; l < kLanes; ++l) {
          const double dr = ar[l] - br[l], di = ai[l] - bi[l];
          ar[l] += br[l];
          ai[l] += bi[l];
          br[l] = dr * wr - di * wi;
          bi[l] = dr * wi + di * wr;
        }
      }
    }
  }

  // 3. Split step: X[k] = E[k] + e^{-2 pi i k / fft_size} O[k] with E = (Z[k] + conj Z[half-k]) / 2,
  //    O = (Z[k] - conj Z[half-k]) / 2i; power |X[k]|^2 for k < half (the Nyquist bin is unused).
  for (int k = 0; k < half; ++k) {
    const int nk = (half - k) & (half - 1);
    const double wr = real_tw_re_[k], wi = real_tw_im_[k];
    const double* __restrict zr = re + static_cast<size_t>(bit_reverse_[k]) * kLanes;
    const double* __restrict zi = im + static_cast<size_t>(bit_reverse_[k]) * kLanes;
    const double* __restrict yr = re + static_cast<size_t>(bit_reverse_[nk]) * kLanes;
    const double* __restrict yi = im + static_cast<size_t>(bit_reverse_[nk]) * kLanes;
    double* __restrict pk = pw + static_cast<size_t>(k) * kLanes;
#pragma omp simd
    for (int l = 0; l < kLanes; ++l) {
      const double er = 0.5 * (zr[l] + yr[l]), ei = 0.5 * (zi[l] - yi[l]);
      const double orr = 0.5 * (zi[l] + yi[l]), oi = -0.5 * (zr[l] - yr[l]);
      const double xr = er + wr * orr - wi * oi;
      const double xi = ei + wr * oi + wi * orr;
      pk[l] = xr * xr + xi * xi;
    }
  }

  // 4. Mel filters (sparse ranges) and log with the FLT_EPSILON floor.
  const int bins = num_bins();
  for (int b = 0; b < bins; ++b) {
    alignas(64) double acc[kLanes] = {};
    const double* w = mel_values_.data() + mel_offset_[b];
    for (int k = mel_begin_[b]; k < mel_end_[b]; ++k) {
      const double wk = w[k - mel_begin_[b]];
      const double* __restrict pk = pw + static_cast<size_t>(k) * kLanes;
#pragma omp simd
      for (int l = 0; l < kLanes; ++l) acc[l] += wk * pk[l];
    }
    alignas(64) float logs[kLanes];
    log_floor_lanes(acc, logs);
    for (int l = 0; l < count; ++l) out[(first + l) * bins + b] = logs[l];
  }
}

std::vector<float> fbank(const std::vector<float>& samples, const FbankConfig& config) {
  return Fbank(config).compute(samples);
}

}  // namespace ipress::audio
