#include "ipress/audio/wav.h"

#include <sndfile.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>

#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"

namespace ipress::audio {
namespace {

// Closes the SNDFILE on scope exit.
struct SndFile {
  SNDFILE* f = nullptr;
  ~SndFile() {
    if (f != nullptr) sf_close(f);
  }
  int close() {
    const int r = f != nullptr ? sf_close(f) : 0;
    f = nullptr;
    return r;
  }
};

}  // namespace

Audio read_wav(const std::string& path) {
  SF_INFO info{};
  SndFile file;
  file.f = sf_open(path.c_str(), SFM_READ, &info);
  if (file.f == nullptr) {
    throw Error("read_wav: cannot read '" + path + "': " + sf_strerror(nullptr));
  }
  if (info.channels < 1 || info.samplerate <= 0) {
    throw Error("read_wav: '" + path + "' has " + std::to_string(info.channels) + " channels at " +
                std::to_string(info.samplerate) + " Hz");
  }
  Audio audio;
  audio.sample_rate_hz = info.samplerate;
  audio.source_channels = info.channels;
  if (info.frames > 0) audio.samples.reserve(static_cast<size_t>(info.frames));
  constexpr sf_count_t kChunk = 8192;
  std::vector<float> buffer(static_cast<size_t>(kChunk) * info.channels);
  for (;;) {
    const sf_count_t got = sf_readf_float(file.f, buffer.data(), kChunk);
    if (got < 0) throw Error("read_wav: read error in '" + path + "': " + sf_strerror(file.f));
    for (sf_count_t i = 0; i < got; ++i) audio.samples.push_back(buffer[static_cast<size_t>(i) * info.channels]);
    if (got < kChunk) break;
  }
  if (sf_error(file.f) != SF_ERR_NO_ERROR) {
    throw Error("read_wav: read error in '" + path + "': " + sf_strerror(file.f));
  }
  return audio;
}

void write_wav(const std::string& path, const std::vector<float>& samples, double sample_rate_hz, WavFormat format) {
  write_wav(path, samples.data(), samples.size(), 1, sample_rate_hz, format);
}

void write_wav(const std::string& path, const float* interleaved, size_t frames, int channels, double sample_rate_hz,
               WavFormat format) {
  if (channels < 1) throw Error("write_wav: '" + path + "': channel count must be >= 1, got " + std::to_string(channels));
  if (!(sample_rate_hz >= 1) || sample_rate_hz > 2147483647.0 || sample_rate_hz != std::round(sample_rate_hz)) {
    throw Error("write_wav: '" + path + "': WAV needs a whole positive sample rate, got " + std::to_string(sample_rate_hz));
  }
  const size_t n = frames * static_cast<size_t>(channels);
  if (n > 0 && interleaved == nullptr) throw Error("write_wav: '" + path + "': null samples");
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(interleaved[i])) {
      throw Error("write_wav: '" + path + "': sample " + std::to_string(i) + " is not finite");
    }
  }
  SF_INFO info{};
  info.samplerate = static_cast<int>(sample_rate_hz);
  info.channels = channels;
  int bits = 0;
  switch (format) {
    case WavFormat::Pcm16: info.format = SF_FORMAT_WAV | SF_FORMAT_PCM_16; bits = 16; break;
    case WavFormat::Pcm24: info.format = SF_FORMAT_WAV | SF_FORMAT_PCM_24; bits = 24; break;
    case WavFormat::Float32: info.format = SF_FORMAT_WAV | SF_FORMAT_FLOAT; break;
  }
  AtomicOutput out(path, "write_wav");
  const std::string tmp = out.tmp().string();
  SndFile file;
  file.f = sf_open(tmp.c_str(), SFM_WRITE, &info);
  if (file.f == nullptr) throw Error("write_wav: cannot create '" + tmp + "': " + sf_strerror(nullptr));
  auto fail = [&](const std::string& what) {
    const std::string message = "write_wav: " + what + " '" + tmp + "': " + sf_strerror(file.f);
    file.close();
    throw Error(message);
  };
  sf_count_t written = 0;
  if (bits == 0) {
    written = sf_writef_float(file.f, interleaved, static_cast<sf_count_t>(frames));
  } else {
    // Quantise ourselves to k / 2^(bits-1) (libsndfile would scale by 2^(bits-1) - 1), then hand
    // libsndfile 32-bit left-aligned integers, which it truncates to the file's width exactly.
    const double scale = std::ldexp(1.0, bits - 1);
    const int64_t hi = static_cast<int64_t>(scale) - 1, lo = -static_cast<int64_t>(scale);
    const int64_t align = int64_t{1} << (32 - bits);
    std::vector<int> q(n);
    for (size_t i = 0; i < n; ++i) {
      const int64_t k = std::clamp<int64_t>(std::llround(static_cast<double>(interleaved[i]) * scale), lo, hi);
      q[i] = static_cast<int>(k * align);
    }
    written = sf_writef_int(file.f, q.data(), static_cast<sf_count_t>(frames));
  }
  if (written != static_cast<sf_count_t>(frames)) fail("write failed for");
  if (file.close() != 0) throw Error("write_wav: cannot finish '" + tmp + "'");
  out.commit();
}

}  // namespace ipress::audio
