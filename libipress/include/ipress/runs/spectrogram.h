#pragma once
// `ipress spectrogram`: a recording's AST input (audio/spectrogram.h) stored as HDF5 and/or PNG.
// HDF5 output: dataset /fbank, float32, frames x 128 (row = 10 ms frame, column = mel bin, 0 lowest),
// attributes on it: schema "ipress.spectrogram" + schema_version 1, sample_rate_hz (16000),
// source_sample_rate_hz, norm_mean, norm_std, frames_computed (before pad/crop), frame_shift_s.
// Both are written to a temporary name and renamed when complete; on any error nothing is left.
// Errors (ipress::Error): those of compute_spectrogram and read_wav (naming the input); unwritable
// outputs (naming them).
#include <string>

#include "ipress/audio/spectrogram.h"

namespace ipress::runs {

void write_spectrogram_h5(const std::string& path, const audio::Spectrogram& spectrogram);

/// Reads in_wav, computes, writes out_h5 and/or out_png (empty = skip; at least one is required).
/// Returns the spectrogram written.
audio::Spectrogram spectrogram_file(const std::string& in_wav, const std::string& out_h5, const std::string& out_png,
                                    const audio::SpectrogramOptions& options);

}  // namespace ipress::runs
