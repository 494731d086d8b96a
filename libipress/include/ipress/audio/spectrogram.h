#pragma once
// The AST input of a recording, as `ipress spectrogram` computes and stores it:
// channel 0 -> resample to 16 kHz (resample.h) -> Kaldi fbank (fbank.h) -> pad/crop to
// target_frames if given -> (x - mean) / (2 std) (ast_input.h).
//
// HDF5 output: dataset /fbank, float32, frames x 128 (row = 10 ms frame, column = mel bin, 0 lowest),
// attributes on it: schema "ipress.spectrogram" + schema_version 1, sample_rate_hz (16000),
// source_sample_rate_hz, norm_mean, norm_std, frames_computed (before pad/crop), frame_shift_s.
// PNG output: width = frames, height = 128, time left to right, low frequencies at the bottom,
// viridis colour map over the picture's own min..max.
// Both are written to a temporary name and renamed when complete; on any error nothing is left.
// Errors (ipress::Error naming the input): unreadable/not audio, no samples, shorter than one
// 25 ms frame, NaN or infinite samples; unwritable outputs (naming them).
#include <cstdint>
#include <string>
#include <vector>

#include "ipress/audio/ast_input.h"
#include "ipress/audio/wav.h"

namespace ipress::audio {

struct SpectrogramOptions {
  int target_frames = 0;  // 0: keep every computed frame
  NormStats stats;        // AudioSet's by default
};

struct Spectrogram {
  std::vector<float> values;  // frames x bins, normalised
  int frames = 0, bins = 0;
  int frames_computed = 0;    // before pad/crop
  double sample_rate_hz = 16000.0, source_sample_rate_hz = 0.0;
  NormStats stats;
};

/// Computes the AST input of audio; `source` names it in error messages.
Spectrogram compute_spectrogram(const Audio& audio, const SpectrogramOptions& options, const std::string& source);

/// The PNG's pixels: height = bins (row 0 = highest mel bin), width = frames, RGB interleaved,
/// viridis over the spectrogram's own min..max.
struct RgbImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // height x width x 3
};
RgbImage render_spectrogram(const Spectrogram& spectrogram);

void write_spectrogram_h5(const std::string& path, const Spectrogram& spectrogram);
void write_spectrogram_png(const std::string& path, const Spectrogram& spectrogram);

/// `ipress spectrogram`: reads in_wav, computes, writes out_h5 and/or out_png (empty = skip; at
/// least one is required). Returns the spectrogram written.
Spectrogram spectrogram_file(const std::string& in_wav, const std::string& out_h5, const std::string& out_png,
                             const SpectrogramOptions& options);

}  // namespace ipress::audio
