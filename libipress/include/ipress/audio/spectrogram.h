#pragma once
// The AST input of a recording, as `ipress spectrogram` computes it (runs/spectrogram.h stores it):
// channel 0 -> resample to 16 kHz (resample.h) -> Kaldi fbank (fbank.h) -> pad/crop to
// target_frames if given -> (x - mean) / (2 std) (ast_input.h).
//
// PNG output: width = frames, height = 128, time left to right, low frequencies at the bottom,
// viridis colour map over the picture's own min..max.
// Errors (ipress::Error naming the input): unreadable/not audio, no samples, shorter than one
// 25 ms frame, NaN or infinite samples; an unwritable PNG (naming it).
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

/// The PNG file's bytes (render_spectrogram, encoded).
std::vector<uint8_t> encode_spectrogram_png(const Spectrogram& spectrogram);
/// Writes the PNG atomically.
void write_spectrogram_png(const std::string& path, const Spectrogram& spectrogram);

}  // namespace ipress::audio
