#include "ipress/real/alsa_mic.h"

#include <alsa/asoundlib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "ipress/base/error.h"

namespace ipress::real {
namespace {

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

snd_pcm_t* pcm_of(void* p) { return static_cast<snd_pcm_t*>(p); }

}  // namespace

void FrameClock::observe(double host_time_s, int64_t frames_total) {
  bounds_.push_back(host_time_s - static_cast<double>(frames_total) / rate_);
  while (bounds_.size() > window_) bounds_.pop_front();
}

double FrameClock::start_s() const {
  if (bounds_.empty()) return 0;
  return *std::min_element(bounds_.begin(), bounds_.end());
}

int64_t FrameClock::frame_at(double t_s) const { return static_cast<int64_t>(std::floor((t_s - start_s()) * rate_)); }

double FrameClock::time_of(int64_t frame) const { return start_s() + static_cast<double>(frame) / rate_; }

double level_dbfs(const std::vector<float>& s) {
  if (s.empty()) return -std::numeric_limits<double>::infinity();
  double sum = 0;
  for (float v : s) sum += static_cast<double>(v) * v;
  const double rms = std::sqrt(sum / static_cast<double>(s.size()));
  return rms > 0 ? 20 * std::log10(rms) : -std::numeric_limits<double>::infinity();
}

AlsaMic::AlsaMic(const AlsaMicConfig& config) : cfg_(config), clock_(config.rate_hz) {
  const std::string& dev = cfg_.device;
  if (cfg_.rate_hz < 8000 || cfg_.rate_hz > 384000) throw Error(dev + ": microphone rate must be in 8000..384000 Hz");
  if (cfg_.channels < 1 || cfg_.channel < 0 || cfg_.channel >= cfg_.channels)
    throw Error(dev + ": channel " + std::to_string(cfg_.channel) + " of " + std::to_string(cfg_.channels) + " channels");
  if (cfg_.period_frames < 16) throw Error(dev + ": period_frames must be >= 16");
  if (!(cfg_.ring_s >= 1)) throw Error(dev + ": ring_s must be >= 1");
  snd_pcm_t* pcm = nullptr;
  int rc = snd_pcm_open(&pcm, dev.c_str(), SND_PCM_STREAM_CAPTURE, 0);
  if (rc < 0) throw Error(dev + ": cannot open the microphone (ALSA: " + snd_strerror(rc) + ")");
  // hw params: interleaved S32_LE at the exact rate (no resampling: a rate the card lacks is an error)
  snd_pcm_hw_params_t* hw = nullptr;
  snd_pcm_hw_params_alloca(&hw);
  auto check = [&](int r, const std::string& what) {
    if (r < 0) {
      snd_pcm_close(pcm);
      throw Error(dev + ": " + what + " (ALSA: " + snd_strerror(r) + ")");
    }
  };
  check(snd_pcm_hw_params_any(pcm, hw), "no capture configuration");
  check(snd_pcm_hw_params_set_rate_resample(pcm, hw, 0), "cannot disable resampling");
  check(snd_pcm_hw_params_set_access(pcm, hw, SND_PCM_ACCESS_RW_INTERLEAVED), "interleaved access not supported");
  check(snd_pcm_hw_params_set_format(pcm, hw, SND_PCM_FORMAT_S32_LE),
        "32-bit samples not supported (use the plughw: device of the card)");
  check(snd_pcm_hw_params_set_channels(pcm, hw, static_cast<unsigned>(cfg_.channels)),
        std::to_string(cfg_.channels) + " channel(s) not supported");
  check(snd_pcm_hw_params_set_rate(pcm, hw, static_cast<unsigned>(cfg_.rate_hz), 0),
        std::to_string(cfg_.rate_hz) + " Hz not supported");
  snd_pcm_uframes_t period = static_cast<snd_pcm_uframes_t>(cfg_.period_frames);
  int dir = 0;
  check(snd_pcm_hw_params_set_period_size_near(pcm, hw, &period, &dir), "period size not supported");
  snd_pcm_uframes_t buffer = period * 8;
  check(snd_pcm_hw_params_set_buffer_size_near(pcm, hw, &buffer), "buffer size not supported");
  check(snd_pcm_hw_params(pcm, hw), "cannot apply the capture configuration");
  cfg_.period_frames = static_cast<int>(period);
  check(snd_pcm_prepare(pcm), "cannot prepare the capture");
  pcm_ = pcm;
  ring_.assign(static_cast<size_t>(cfg_.ring_s * cfg_.rate_hz), 0.0f);
  check(snd_pcm_start(pcm), "cannot start the capture");
  thread_ = std::thread([this] { capture_loop(); });
}

AlsaMic::~AlsaMic() {
  quit_ = true;
  if (thread_.joinable()) thread_.join();
  if (pcm_) {
    snd_pcm_drop(pcm_of(pcm_));
    snd_pcm_close(pcm_of(pcm_));
  }
}

void AlsaMic::fail(const std::string& why) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (error_.empty()) error_ = cfg_.device + ": " + why;
}

void AlsaMic::capture_loop() {
  snd_pcm_t* pcm = pcm_of(pcm_);
  const int ch = cfg_.channels;
  std::vector<int32_t> buf(static_cast<size_t>(cfg_.period_frames) * ch);
  const size_t cap = ring_.size();
  const double started = now_s();
  while (!quit_) {
    if (cfg_.realtime_pace) {
      const double due = started + static_cast<double>(frames() + cfg_.period_frames) / cfg_.rate_hz;
      std::this_thread::sleep_until(std::chrono::steady_clock::time_point(std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(due))));
    }
    // wait at most 100 ms at a time so that quit_ is seen
    const int w = snd_pcm_wait(pcm, 100);
    if (w == 0) continue;
    snd_pcm_sframes_t n = snd_pcm_readi(pcm, buf.data(), static_cast<snd_pcm_uframes_t>(cfg_.period_frames));
    const double t = now_s();
    if (n == -EPIPE || n == -ESTRPIPE) {
      ++overruns_;
      if (snd_pcm_recover(pcm, static_cast<int>(n), 1) < 0 || snd_pcm_start(pcm) < 0) {
        fail("capture overrun could not be recovered");
        return;
      }
      continue;
    }
    if (n == -EAGAIN) continue;
    if (n < 0) {
      fail(std::string("capture failed (ALSA: ") + snd_strerror(static_cast<int>(n)) + ")");
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    int64_t take = n;
    if (cfg_.stop_after_frames > 0) take = std::min<int64_t>(take, cfg_.stop_after_frames - frames_);
    for (int64_t i = 0; i < take; ++i) {
      const int32_t x = buf[static_cast<size_t>(i * ch + cfg_.channel)];
      ring_[static_cast<size_t>((frames_ + i) % static_cast<int64_t>(cap))] = static_cast<float>(x >> 8) / 8388608.0f;
    }
    frames_ += take;
    clock_.observe(t, frames_);
    if (cfg_.stop_after_frames > 0 && frames_ >= cfg_.stop_after_frames) {
      finished_ = true;
      return;
    }
  }
}

int64_t AlsaMic::frames() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return frames_;
}

bool AlsaMic::copy(int64_t from, int64_t to, std::vector<float>& out) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const int64_t cap = static_cast<int64_t>(ring_.size());
  if (from < 0 || to < from || to > frames_ || from < frames_ - cap) return false;
  out.resize(static_cast<size_t>(to - from));
  for (int64_t f = from; f < to; ++f) out[static_cast<size_t>(f - from)] = ring_[static_cast<size_t>(f % cap)];
  return true;
}

bool AlsaMic::wait_for(int64_t frame, double timeout_s) const {
  const double end = now_s() + timeout_s;
  for (;;) {
    if (frames() >= frame) return true;
    if (!ok() || now_s() > end || finished_) return frames() >= frame;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

FrameClock AlsaMic::clock() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return clock_;
}

bool AlsaMic::ok() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return error_.empty();
}

std::string AlsaMic::error() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return error_;
}

}  // namespace ipress::real
