// AudioWindows: per-step 3-s fbank windows of episode files (see data/audio_windows.h).
#include "ipress/data/audio_windows.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "ipress/audio/resample.h"
#include "ipress/base/error.h"

namespace ipress::data {

namespace {
constexpr double kRate16k = 16000.0;
}

std::vector<std::string> split_episodes(const DatasetReader& reader, const std::string& split) {
  if (!reader.file().exists("mask/" + split))
    throw Error(reader.path() + ": has no /mask/" + split + " (collect writes it; use --valid-fraction > 0)");
  std::vector<std::string> names = reader.mask(split);
  if (names.empty())
    throw Error(reader.path() + ": split '" + split + "' is empty (collect with --valid-fraction > 0 and >= 2 episodes)");
  return names;
}

AudioWindows::AudioWindows(const DatasetReader& reader, std::vector<std::string> names, bool require_labels)
    : fbank_(audio::FbankConfig{}), path_(reader.path()) {
  if (names.empty()) names = reader.episodes();
  if (names.empty()) throw Error(path_ + ": has no episodes");
  const double control_hz = reader.info().control_rate_hz;
  for (const std::string& name : names) {
    if (std::find(reader.episodes().begin(), reader.episodes().end(), name) == reader.episodes().end())
      throw Error(path_ + ": no episode '" + name + "'");
    h5::Group g = reader.episode_group(name);
    const std::string where = path_ + ": /data/" + name;
    EpisodeAudio ep;
    ep.name = name;
    ep.num_steps = g.attr_int("num_samples");
    if (ep.num_steps <= 0) throw Error(where + ": num_samples is " + std::to_string(ep.num_steps));
    if (!g.is_dataset("obs/button_state")) {
      if (require_labels)
        throw Error(where + ": has no obs/button_state (the instrumented labels the click detector is trained on)");
      ep.labels.assign(static_cast<size_t>(ep.num_steps), 0);
    } else {
      ep.labels = g.open_dataset("obs/button_state").read<uint8_t>();
      if (static_cast<int64_t>(ep.labels.size()) != ep.num_steps)
        throw Error(where + "/obs/button_state: " + std::to_string(ep.labels.size()) + " values for " +
                    std::to_string(ep.num_steps) + " steps");
    }
    for (int64_t t = 0; t < ep.num_steps; ++t) {
      if (ep.labels[t] > 1) throw Error(where + "/obs/button_state: value " + std::to_string(ep.labels[t]) + " is not 0/1");
      if (ep.labels[t] == 1 && ep.press_step < 0) ep.press_step = t;
    }
    if (!g.is_dataset("audio/mic")) throw Error(where + ": has no audio/mic");
    h5::Dataset mic_ds = g.open_dataset("audio/mic");
    const double mic_hz = mic_ds.attr_double("rate_hz");
    const int64_t preroll = mic_ds.attr_int("preroll_samples");
    const double step_in = mic_hz / control_hz;
    const double ratio = mic_hz / kRate16k;
    if (std::abs(step_in - std::round(step_in)) > 1e-9 || std::abs(ratio - std::round(ratio)) > 1e-9 ||
        std::llround(step_in) % std::llround(ratio) != 0)
      throw Error(where + "/audio/mic: rate " + std::to_string(mic_hz) + " Hz is not an integer multiple of 16 kHz "
                  "with a whole number of 16-kHz samples per control step");
    const int64_t r = std::llround(ratio);
    if (preroll % r != 0)
      throw Error(where + "/audio/mic: preroll_samples " + std::to_string(preroll) + " is not a multiple of " +
                  std::to_string(r) + " (the 16-kHz grid)");
    ep.step16k = std::llround(step_in) / r;
    ep.start16k_step0 = preroll / r - kWindowSamples16k;
    if (ep.start16k_step0 < 0)
      throw Error(where + "/audio/mic: pre-roll of " + std::to_string(preroll) + " samples is shorter than one 3-s window");
    std::vector<float> mic = mic_ds.read<float>();
    const int64_t need = preroll + static_cast<int64_t>(std::llround(step_in)) * (ep.num_steps - 1);
    if (static_cast<int64_t>(mic.size()) < need)
      throw Error(where + "/audio/mic: " + std::to_string(mic.size()) + " samples, the window of the last step needs " +
                  std::to_string(need));
    std::vector<float> y = audio::resample(mic, mic_hz, kRate16k);
    const int64_t last_end = ep.start16k_step0 + ep.step16k * (ep.num_steps - 1) + kWindowSamples16k;
    if (static_cast<int64_t>(y.size()) < last_end) y.resize(static_cast<size_t>(last_end), 0.0f);
    const int shift = fbank_.frame_shift();
    if (ep.start16k_step0 % shift == 0 && ep.step16k % shift == 0) {
      ep.aligned = true;
      ep.first_frame = ep.start16k_step0 / shift;
      ep.frames_per_step = ep.step16k / shift;
      // Only the span the windows cover.
      const int64_t begin = ep.start16k_step0;
      ep.fbank = fbank_.compute(y.data() + begin, static_cast<size_t>(last_end - begin));
      ep.first_frame = 0;
      const int64_t rows = static_cast<int64_t>(ep.fbank.size()) / kWindowBins;
      if (ep.frames_per_step * (ep.num_steps - 1) + kWindowFrames > rows)
        throw Error(where + ": internal: fbank has " + std::to_string(rows) + " rows, too few for the windows");
    } else {
      ep.signal16k = std::move(y);
    }
    offsets_.push_back(total_);
    total_ += ep.num_steps;
    episodes_.push_back(std::move(ep));
  }
}

std::pair<int64_t, int64_t> AudioWindows::locate(int64_t k) const {
  if (k < 0 || k >= total_) throw Error("AudioWindows: window " + std::to_string(k) + " out of range [0, " + std::to_string(total_) + ")");
  auto it = std::upper_bound(offsets_.begin(), offsets_.end(), k);
  const int64_t e = static_cast<int64_t>(it - offsets_.begin()) - 1;
  return {e, k - offsets_[static_cast<size_t>(e)]};
}

uint8_t AudioWindows::label(int64_t episode, int64_t step) const {
  const EpisodeAudio& ep = episodes_.at(static_cast<size_t>(episode));
  if (step < 0 || step >= ep.num_steps) throw Error("AudioWindows: step " + std::to_string(step) + " out of range for " + ep.name);
  return ep.labels[static_cast<size_t>(step)];
}

void AudioWindows::raw_window(int64_t episode, int64_t step, float* out) const {
  const EpisodeAudio& ep = episodes_.at(static_cast<size_t>(episode));
  if (step < 0 || step >= ep.num_steps) throw Error("AudioWindows: step " + std::to_string(step) + " out of range for " + ep.name);
  if (ep.aligned) {
    const float* src = ep.fbank.data() + (ep.first_frame + step * ep.frames_per_step) * kWindowBins;
    std::memcpy(out, src, sizeof(float) * kWindowFrames * kWindowBins);
  } else {
    const float* src = ep.signal16k.data() + ep.start16k_step0 + step * ep.step16k;
    fbank_.compute_into(src, kWindowSamples16k, out);
  }
}

void AudioWindows::window(int64_t episode, int64_t step, float* out, const audio::NormStats& stats) const {
  raw_window(episode, step, out);
  const float scale = 1.0f / (2.0f * stats.std);
  for (int i = 0; i < kWindowFrames * kWindowBins; ++i) out[i] = (out[i] - stats.mean) * scale;
}

audio::NormStats AudioWindows::norm_stats() const {
  double sum = 0, sum2 = 0;
  int64_t n = 0;
  std::vector<float> buf(kWindowFrames * kWindowBins);
  for (int64_t e = 0; e < num_episodes(); ++e) {
    const EpisodeAudio& ep = episodes_[static_cast<size_t>(e)];
    if (ep.aligned) {
      for (float v : ep.fbank) { sum += v; sum2 += static_cast<double>(v) * v; }
      n += static_cast<int64_t>(ep.fbank.size());
    } else {
      for (int64_t t = 0; t < ep.num_steps; ++t) {
        raw_window(e, t, buf.data());
        for (float v : buf) { sum += v; sum2 += static_cast<double>(v) * v; }
        n += static_cast<int64_t>(buf.size());
      }
    }
  }
  if (n < 2) throw Error(path_ + ": too few values for normalisation statistics");
  const double mean = sum / n;
  const double var = std::max(0.0, (sum2 - n * mean * mean) / (n - 1));
  audio::NormStats s;
  s.mean = static_cast<float>(mean);
  s.std = static_cast<float>(std::sqrt(var));
  if (!(s.std > 0)) throw Error(path_ + ": log-mel values have zero variance (silent microphone?)");
  return s;
}

std::vector<int64_t> press_onsets(const EpisodeAudio& ep) {
  std::vector<int64_t> onsets;
  for (size_t t = 0; t < ep.labels.size(); ++t)
    if (ep.labels[t] && (t == 0 || !ep.labels[t - 1])) onsets.push_back(static_cast<int64_t>(t));
  return onsets;
}

}  // namespace ipress::data
