#include "ipress/eval/live_audio.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "ipress/base/error.h"

namespace ipress::eval {
namespace {

const LiveAudioConfig& checked(const LiveAudioConfig& c) {
  if (!(std::isfinite(c.window_s) && c.window_s > 0)) throw Error("LiveAudio: window_s must be > 0, got " + std::to_string(c.window_s));
  if (!(std::isfinite(c.latency_s) && c.latency_s >= 0))
    throw Error("LiveAudio: latency_s must be >= 0, got " + std::to_string(c.latency_s));
  if (!(std::isfinite(c.mic_rate_hz) && c.mic_rate_hz > 0)) throw Error("LiveAudio: mic_rate_hz must be > 0");
  return c;
}

}  // namespace

LiveAudio::LiveAudio(const LiveAudioConfig& config)
    : config_(checked(config)),
      resampler_(config.mic_rate_hz, config.fbank.sample_rate_hz),
      fbank_(config.fbank),
      window_samples_(std::llround(config.window_s * config.fbank.sample_rate_hz)),
      latency_samples_(std::llround(config.latency_s * config.fbank.sample_rate_hz)) {
  if (fbank_.num_frames(window_samples_) < 1) throw Error("LiveAudio: window_s is shorter than one fbank frame");
}

void LiveAudio::reset(const std::vector<float>& preroll) {
  resampler_.reset();
  buffer_.clear();
  base_ = 0;
  push(preroll);
}

void LiveAudio::push(const std::vector<float>& block) {
  for (float v : block)
    if (!std::isfinite(v)) throw Error("LiveAudio: non-finite microphone sample");
  resampler_.process(block.data(), block.size(), buffer_);
  // keep the window plus the latency (and a margin of one window) behind the newest sample
  const int64_t keep = 2 * window_samples_ + latency_samples_;
  const int64_t excess = static_cast<int64_t>(buffer_.size()) - keep;
  if (excess > window_samples_) {
    buffer_.erase(buffer_.begin(), buffer_.begin() + excess);
    base_ += excess;
  }
}

int64_t LiveAudio::window_end() const {
  // the 16-kHz index of "now" = samples received so far at the target rate
  const int64_t now = static_cast<int64_t>(
      std::floor(static_cast<double>(resampler_.samples_in()) * config_.fbank.sample_rate_hz / config_.mic_rate_hz));
  return std::max<int64_t>(0, std::min<int64_t>(now - latency_samples_, resampler_.samples_out()));
}

double LiveAudio::effective_latency_s() const {
  const double now_s = static_cast<double>(resampler_.samples_in()) / config_.mic_rate_hz;
  return now_s - static_cast<double>(window_end()) / config_.fbank.sample_rate_hz;
}

int64_t LiveAudio::num_frames() const { return fbank_.num_frames(window_samples_); }

std::vector<float> LiveAudio::window() const {
  std::vector<float> w(static_cast<size_t>(window_samples_), 0.0f);
  const int64_t end = window_end();
  const int64_t begin = end - window_samples_;
  for (int64_t k = std::max(begin, base_); k < end; ++k) w[static_cast<size_t>(k - begin)] = buffer_[static_cast<size_t>(k - base_)];
  return w;
}

std::vector<float> LiveAudio::features() const {
  std::vector<float> f = fbank_.compute(window());
  audio::normalise(f, config_.norm);
  return f;
}

EffectiveLatency measure_effective_latency(const LiveAudioConfig& config, int64_t preroll_samples,
                                           int64_t block_samples, int ticks) {
  if (block_samples < 1 || ticks < 1) throw Error("LiveAudio: the latency probe needs a positive block and tick count");
  LiveAudio live(config);
  live.reset(std::vector<float>(static_cast<size_t>(std::max<int64_t>(0, preroll_samples)), 0.0f));
  const std::vector<float> block(static_cast<size_t>(block_samples), 0.0f);
  EffectiveLatency out;
  for (int t = 0; t < ticks; ++t) {
    live.push(block);
    const double l = live.effective_latency_s();
    out.mean_s += l / ticks;
    out.max_s = std::max(out.max_s, l);
  }
  return out;
}

}  // namespace ipress::eval
