#include "ipress/audio/spectrogram.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "ipress/audio/fbank.h"
#include "ipress/audio/resample.h"
#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"

namespace ipress::audio {
namespace {

constexpr double kAstRateHz = 16000.0;

std::vector<uint8_t> encode_png(const Spectrogram& s) {
  RgbImage image = render_spectrogram(s);
  cv::Mat rgb(image.height, image.width, CV_8UC3, image.rgb.data());
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  std::vector<uint8_t> bytes;
  if (!cv::imencode(".png", bgr, bytes)) throw Error("write_spectrogram_png: PNG encoding failed");
  return bytes;
}

}  // namespace

RgbImage render_spectrogram(const Spectrogram& s) {
  if (s.frames <= 0 || s.bins <= 0 || s.values.size() != static_cast<size_t>(s.frames) * s.bins) {
    throw Error("render_spectrogram: empty or inconsistent spectrogram (" + std::to_string(s.frames) + " x " +
                std::to_string(s.bins) + ", " + std::to_string(s.values.size()) + " values)");
  }
  const auto [lo_it, hi_it] = std::minmax_element(s.values.begin(), s.values.end());
  const float lo = *lo_it, range = std::max(*hi_it - *lo_it, 1e-12f);
  cv::Mat gray(s.bins, s.frames, CV_8UC1);
  for (int b = 0; b < s.bins; ++b) {
    uint8_t* row = gray.ptr<uint8_t>(s.bins - 1 - b);  // low frequencies at the bottom
    for (int t = 0; t < s.frames; ++t) {
      const float v = (s.values[static_cast<size_t>(t) * s.bins + b] - lo) / range;
      row[t] = static_cast<uint8_t>(std::lround(std::clamp(v, 0.0f, 1.0f) * 255.0f));
    }
  }
  cv::Mat bgr;
  cv::applyColorMap(gray, bgr, cv::COLORMAP_VIRIDIS);
  RgbImage image;
  image.width = s.frames;
  image.height = s.bins;
  image.rgb.resize(static_cast<size_t>(image.width) * image.height * 3);
  cv::Mat rgb(image.height, image.width, CV_8UC3, image.rgb.data());
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return image;
}

Spectrogram compute_spectrogram(const Audio& audio, const SpectrogramOptions& options, const std::string& source) {
  const std::vector<float>& x = audio.samples;
  if (x.empty()) throw Error(source + ": no audio samples");
  if (!(audio.sample_rate_hz > 0)) throw Error(source + ": bad sample rate " + std::to_string(audio.sample_rate_hz));
  for (size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i])) {
      throw Error(source + ": sample " + std::to_string(i) + " is " + (std::isnan(x[i]) ? "NaN" : "infinite") +
                  " (the audio must be finite)");
    }
  }
  const double duration_ms = 1000.0 * static_cast<double>(x.size()) / audio.sample_rate_hz;
  if (duration_ms < 25.0) {
    char msg[160];
    std::snprintf(msg, sizeof msg, ": %.1f ms of audio is shorter than one 25 ms fbank frame", duration_ms);
    throw Error(source + msg);
  }
  if (options.target_frames < 0) throw Error("spectrogram: target frames must be >= 0, got " + std::to_string(options.target_frames));
  const std::vector<float> wave = resample(x, audio.sample_rate_hz, kAstRateHz);
  const Fbank fb;
  if (fb.num_frames(static_cast<int64_t>(wave.size())) == 0) {
    throw Error(source + ": " + std::to_string(wave.size()) + " samples at 16 kHz after resampling is shorter than one 25 ms frame");
  }
  Spectrogram s;
  s.values = fb.compute(wave);
  s.bins = fb.num_bins();
  s.frames_computed = static_cast<int>(s.values.size() / s.bins);
  if (options.target_frames > 0) s.values = pad_or_crop(s.values, s.bins, options.target_frames);
  s.frames = static_cast<int>(s.values.size() / s.bins);
  normalise(s.values, options.stats);
  s.stats = options.stats;
  s.sample_rate_hz = kAstRateHz;
  s.source_sample_rate_hz = audio.sample_rate_hz;
  return s;
}

std::vector<uint8_t> encode_spectrogram_png(const Spectrogram& s) { return encode_png(s); }

void write_spectrogram_png(const std::string& path, const Spectrogram& s) { write_bytes_atomic(path, encode_png(s)); }

}  // namespace ipress::audio
