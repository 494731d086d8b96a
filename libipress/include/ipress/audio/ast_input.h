#pragma once
// AST's dataloader steps after the fbank (YuanGongND/ast src/dataloader.py), on row-major
// frames x bins log-mel arrays:
//   pad_or_crop -> [spec_augment, training only] -> normalise.
// pad_or_crop pads with zeros at the end in the log domain (or keeps the first target frames);
// spec_augment masks with the value 0 BEFORE normalisation, as AST does, so padded and masked
// cells both become (0 - mean) / (2 std) = +0.467 with AudioSet's statistics.
// Errors (ipress::Error): sizes that are not frames x bins, target <= 0, std <= 0 or not finite.
#include <cstdint>
#include <vector>

#include "ipress/base/rng.h"

namespace ipress::audio {

/// Normalisation statistics of log-mel values. Defaults: AudioSet (AST's pretraining set).
struct NormStats {
  float mean = -4.2677393f;
  float std = 4.5689974f;
};

/// Frames x bins -> target_frames x bins: zero rows appended, or the first target_frames kept.
std::vector<float> pad_or_crop(const std::vector<float>& fbank, int bins, int target_frames);

/// In place: x = (x - mean) / (2 std).
void normalise(std::vector<float>& fbank, const NormStats& stats = {});

/// Mean and (unbiased, as torch.std) standard deviation of all values of all spectrograms
/// (pooled, accumulated in double). Needs at least 2 values in total.
NormStats compute_norm_stats(const std::vector<std::vector<float>>& spectrograms);

/// SpecAugment as torchaudio's FrequencyMasking(freq_mask) then TimeMasking(time_mask) (one mask
/// each, iid_masks=False): width w = U*param, start = floor(U' * (size - w)), cells
/// [start, start + floor(w)) set to value. A param of 0 disables that mask.
/// Returns the masks used ({freq_begin, freq_end, time_begin, time_end}).
struct SpecAugmentMasks {
  int freq_begin = 0, freq_end = 0, time_begin = 0, time_end = 0;
};
SpecAugmentMasks spec_augment(std::vector<float>& fbank, int bins, int freq_mask_param, int time_mask_param,
                              Generator& rng, float value = 0.0f);

}  // namespace ipress::audio
