#pragma once
// The fingertip microphone through ALSA: capture at rate_hz (48 kHz) in S32_LE (24-bit converters
// deliver their samples MSB-aligned; a "plughw:" or "default" device converts whatever the card
// has) on a thread, into a ring buffer indexed by the absolute frame number since the start, with
// a mapping from frames to the host's steady clock (FrameClock). Samples are stored as the dataset
// holds them: (x >> 8) / 2^23, i.e. k / 2^23 in [-1, 1) (datasets/SCHEMA.md audio/mic); channel
// `channel` of an interleaved multi-channel capture.
// The device is any ALSA PCM name: "hw:1,0", "plughw:CARD=Mic", "default", or one defined in an
// asoundrc (the tests read a raw file through ALSA's own file plugin with a null slave).
#include <atomic>
#include <cstdint>
#include <deque>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace ipress::real {

/// Frame number <-> host time [s]. Each observation (host time when a read returned, frames read
/// in total by then) bounds the time of frame 0 from above (the read returns after its last frame
/// was captured); the estimate is the smallest bound among the last `window` observations, so it
/// follows a slow drift of the sound card's clock against the host's.
class FrameClock {
 public:
  explicit FrameClock(double rate_hz, size_t window = 200) : rate_(rate_hz), window_(window) {}
  void observe(double host_time_s, int64_t frames_total);
  bool ready() const { return !bounds_.empty(); }
  /// Host time of frame 0 (the current estimate).
  double start_s() const;
  /// The frame captured at host time t (floor), and the host time of frame f.
  int64_t frame_at(double t_s) const;
  double time_of(int64_t frame) const;

 private:
  double rate_;
  size_t window_;
  std::deque<double> bounds_;
};

struct AlsaMicConfig {
  std::string device = "default";
  int rate_hz = 48000;
  int channels = 1;           // channels to open the device with
  int channel = 0;            // the one kept
  int period_frames = 240;    // 5 ms per read: a tick's last samples arrive <= 5 ms after it
  double ring_s = 10.0;       // kept for copy(): the pre-roll (3 s) and a few ticks of slack
  int64_t stop_after_frames = 0;  // > 0: capture this many frames, then stop (cell-check's level)
  /// For PCMs that are not paced by a sound card (ALSA's file plugin replaying a recording): never
  /// read ahead of the wall clock, as a card would deliver the frames.
  bool realtime_pace = false;
};

class AlsaMic {
 public:
  /// Opens and starts the capture. ipress::Error naming the device if it cannot be opened or does
  /// not take the rate / format / channels.
  explicit AlsaMic(const AlsaMicConfig& config);
  ~AlsaMic();
  AlsaMic(const AlsaMic&) = delete;
  AlsaMic& operator=(const AlsaMic&) = delete;

  const AlsaMicConfig& config() const { return cfg_; }
  /// Frames captured so far (the next frame's number).
  int64_t frames() const;
  /// Frames [from, to) into out (resized); false if any of them is not in the ring (not captured
  /// yet, or overwritten).
  bool copy(int64_t from, int64_t to, std::vector<float>& out) const;
  /// Waits until frame `frame - 1` is captured; false after timeout_s or on a failure.
  bool wait_for(int64_t frame, double timeout_s) const;
  /// The frame clock (frame <-> host time), a copy.
  FrameClock clock() const;
  /// Overruns the driver reported (samples lost and recovered from).
  int64_t overruns() const { return overruns_.load(); }
  bool ok() const;
  std::string error() const;
  /// True once stop_after_frames were captured.
  bool finished() const { return finished_.load(); }

 private:
  void capture_loop();
  void fail(const std::string& why);

  AlsaMicConfig cfg_;
  void* pcm_ = nullptr;  // snd_pcm_t (kept out of the header: ALSA is private to the layer)
  mutable std::mutex mutex_;
  std::vector<float> ring_;
  int64_t frames_ = 0;
  FrameClock clock_;
  std::string error_;
  std::atomic<int64_t> overruns_{0};
  std::atomic<bool> quit_{false}, finished_{false};
  std::thread thread_;
};

/// RMS level in dBFS of samples in [-1, 1) (-inf for silence): what cell-check prints.
double level_dbfs(const std::vector<float>& samples);

}  // namespace ipress::real
