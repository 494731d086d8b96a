#pragma once
// WAV files through libsndfile.
// Reading: any format libsndfile opens (PCM 8/16/24/32, float, double; also FLAC/OGG if built in),
// any rate; multichannel files give channel 0 (as AST's torchaudio path does). PCM is scaled by
// 1 / 2^(bits-1) into [-1, 1) (torchaudio.load's convention); float files are returned as stored.
// Writing: mono or interleaved multichannel, 16-bit or 24-bit PCM (samples rounded to k / 2^(bits-1)
// and clipped to [-1, 1 - 2^-(bits-1)], so 24-bit audio such as the fingertip mic's round-trips
// exactly) or 32-bit float. The file is written to "<path>.tmp" and renamed when complete.
// Errors (ipress::Error, naming the file): cannot open or not a sound file, read/write failure,
// non-finite samples or a bad rate/channel count on write.
#include <cstddef>
#include <string>
#include <vector>

namespace ipress::audio {

struct Audio {
  std::vector<float> samples;  // mono (channel 0)
  double sample_rate_hz = 0;
  int source_channels = 1;     // channels in the file that was read
};

enum class WavFormat { Pcm16, Pcm24, Float32 };

/// Reads channel 0 of a sound file.
Audio read_wav(const std::string& path);

/// Writes mono samples.
void write_wav(const std::string& path, const std::vector<float>& samples, double sample_rate_hz,
               WavFormat format = WavFormat::Pcm24);
/// Writes frames x channels interleaved samples.
void write_wav(const std::string& path, const float* interleaved, size_t frames, int channels,
               double sample_rate_hz, WavFormat format = WavFormat::Pcm24);

}  // namespace ipress::audio
