#pragma once
// The click detector's inputs from an episode file: for every control step t of every episode the
// 3-s microphone window ENDING at step t (datasets/SCHEMA.md: mic[P + t*r - 3*48000, P + t*r) with
// r = mic_rate / control_rate), as AST's frontend sees it (DESIGN.md 4):
//   48 kHz mic -> 16 kHz (audio::resample, whole episode once; output sample k = time k / 16 kHz)
//   -> Kaldi fbank (128 bins, 25 ms / 10 ms) -> rows [first_frame + t*frames_per_step, + 298)
//   -> audio::normalise with the caller's NormStats.
// When the 16-kHz window start is a multiple of the 160-sample frame shift (P = 3 s and 10 Hz
// control do this: 1600 samples = 10 frames per step) the fbank is computed once per episode and
// windows are row slices of it; they equal the fbank of the window's own samples exactly,
// because every Kaldi frame only sees its own 400 samples. Otherwise each window's fbank is
// computed from its 48000 samples on demand (same numbers, slower).
// Label of (episode, t) = obs/button_state[t] (0/1).
// Errors (ipress::Error, naming the file/episode): an episode without obs/button_state or
// audio/mic, a pre-roll shorter than one window, mic rate not a multiple of 16 kHz's frame
// grid, an unknown episode name, an empty split.
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/audio/ast_input.h"
#include "ipress/audio/fbank.h"
#include "ipress/data/dataset.h"

namespace ipress::data {

constexpr int kWindowFrames = 298;   // 3 s of 10-ms frames (Kaldi snip_edges)
constexpr int kWindowBins = 128;
constexpr int kWindowSamples16k = 48000;

/// One episode's audio, resampled and (when aligned) turned into fbank rows.
struct EpisodeAudio {
  std::string name;
  int64_t num_steps = 0;
  int64_t press_step = -1;             // first t with label 1 (-1 if none)
  std::vector<uint8_t> labels;         // (num_steps,) button_state
  std::vector<float> signal16k;        // whole episode at 16 kHz (kept only when not aligned)
  int64_t start16k_step0 = 0;          // 16-kHz index where the window of step 0 starts
  int64_t step16k = 0;                 // 16-kHz samples per control step
  bool aligned = false;                // windows are row slices of `fbank`
  std::vector<float> fbank;            // (num_frames, 128) raw log-mel rows when aligned
  int64_t first_frame = 0;             // row where step 0's window starts (aligned)
  int64_t frames_per_step = 0;         // (aligned)
};

/// The press onsets of ep: the steps t with label 1 whose previous label is 0 (or t = 0), ascending.
std::vector<int64_t> press_onsets(const EpisodeAudio& ep);

class AudioWindows {
 public:
  /// Loads and preprocesses the named episodes of reader (all episodes if names is empty).
  /// require_labels: obs/button_state must be present (else labels are all 0).
  AudioWindows(const DatasetReader& reader, std::vector<std::string> names, bool require_labels = true);

  int64_t num_episodes() const { return static_cast<int64_t>(episodes_.size()); }
  const EpisodeAudio& episode(int64_t i) const { return episodes_.at(static_cast<size_t>(i)); }
  /// Total number of windows (sum of num_steps).
  int64_t size() const { return total_; }
  /// (episode index, step) of flat window index k in episode order.
  std::pair<int64_t, int64_t> locate(int64_t k) const;
  uint8_t label(int64_t episode, int64_t step) const;

  /// Raw (not normalised) log-mel window of (episode, step): 298 x 128 floats into out.
  void raw_window(int64_t episode, int64_t step, float* out) const;
  /// Normalised window ((x - mean) / (2 std)).
  void window(int64_t episode, int64_t step, float* out, const audio::NormStats& stats) const;

  /// Mean / std of the raw log-mel values of all windows' frames (each frame of an episode counted
  /// once over the span the windows cover), pooled over the episodes.
  audio::NormStats norm_stats() const;

 private:
  std::vector<EpisodeAudio> episodes_;
  std::vector<int64_t> offsets_;  // flat index of each episode's step 0
  int64_t total_ = 0;
  audio::Fbank fbank_;
  std::string path_;
};

/// The split of reader's file: /mask/<split> names; throws ipress::Error naming the file if the
/// split is missing or empty ("split 'valid' of FILE is empty: collect with --valid-fraction > 0").
std::vector<std::string> split_episodes(const DatasetReader& reader, const std::string& split);

}  // namespace ipress::data
