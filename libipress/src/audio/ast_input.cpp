#include "ipress/audio/ast_input.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "ipress/base/error.h"

namespace ipress::audio {
namespace {

int64_t frames_of(const std::vector<float>& fbank, int bins, const char* op) {
  if (bins <= 0 || fbank.size() % static_cast<size_t>(bins) != 0) {
    throw Error(std::string(op) + ": " + std::to_string(fbank.size()) + " values are not frames x " +
                std::to_string(bins) + " bins");
  }
  return static_cast<int64_t>(fbank.size() / bins);
}

// torchaudio.functional.mask_along_axis: value = rand * param; min_value = rand * (size - value);
// the mask is [long(min_value), long(min_value) + long(value)).
void draw_mask(int size, int param, Generator& rng, int& begin, int& end) {
  const double width = rng.uniform() * param;
  const double start = rng.uniform() * (size - width);
  begin = static_cast<int>(start);
  end = begin + static_cast<int>(width);
  begin = std::clamp(begin, 0, size);
  end = std::clamp(end, begin, size);
}

}  // namespace

std::vector<float> pad_or_crop(const std::vector<float>& fbank, int bins, int target_frames) {
  frames_of(fbank, bins, "pad_or_crop");
  if (target_frames <= 0) throw Error("pad_or_crop: target_frames must be > 0, got " + std::to_string(target_frames));
  std::vector<float> out(static_cast<size_t>(target_frames) * bins, 0.0f);
  std::copy_n(fbank.begin(), std::min(fbank.size(), out.size()), out.begin());
  return out;
}

void normalise(std::vector<float>& fbank, const NormStats& stats) {
  if (!std::isfinite(stats.mean) || !std::isfinite(stats.std) || !(stats.std > 0)) {
    throw Error("normalise: need a finite mean and std > 0, got mean " + std::to_string(stats.mean) + ", std " +
                std::to_string(stats.std));
  }
  // Same float32 arithmetic as AST's (fbank - mean) / (std * 2).
  const float denom = stats.std * 2.0f;
  for (float& v : fbank) v = (v - stats.mean) / denom;
}

NormStats compute_norm_stats(const std::vector<std::vector<float>>& spectrograms) {
  double n = 0, sum = 0;
  for (const auto& s : spectrograms) {
    for (float v : s) sum += v;
    n += static_cast<double>(s.size());
  }
  if (n < 2) throw Error("compute_norm_stats: need at least 2 values, got " + std::to_string(static_cast<int64_t>(n)));
  const double mean = sum / n;
  double sq = 0;  // second pass: no cancellation
  for (const auto& s : spectrograms) {
    for (float v : s) sq += (v - mean) * (v - mean);
  }
  NormStats stats;
  stats.mean = static_cast<float>(mean);
  stats.std = static_cast<float>(std::sqrt(sq / (n - 1)));
  if (!(stats.std > 0) || !std::isfinite(stats.mean)) {
    throw Error("compute_norm_stats: the values have no spread (std " + std::to_string(stats.std) + ") or are not finite");
  }
  return stats;
}

SpecAugmentMasks spec_augment(std::vector<float>& fbank, int bins, int freq_mask_param, int time_mask_param,
                              Generator& rng, float value) {
  const int64_t frames = frames_of(fbank, bins, "spec_augment");
  if (freq_mask_param < 0 || time_mask_param < 0) {
    throw Error("spec_augment: mask parameters must be >= 0, got " + std::to_string(freq_mask_param) + ", " +
                std::to_string(time_mask_param));
  }
  SpecAugmentMasks m;
  if (freq_mask_param > 0) draw_mask(bins, freq_mask_param, rng, m.freq_begin, m.freq_end);
  if (time_mask_param > 0) draw_mask(static_cast<int>(frames), time_mask_param, rng, m.time_begin, m.time_end);
  for (int64_t t = 0; t < frames; ++t) {
    float* row = fbank.data() + t * bins;
    if (t >= m.time_begin && t < m.time_end) {
      std::fill(row, row + bins, value);
    } else {
      std::fill(row + m.freq_begin, row + m.freq_end, value);
    }
  }
  return m;
}

}  // namespace ipress::audio
