// A sound file as `ipress features --wav` / the live-audio import read it (libsndfile underneath).
#include <cmath>
#include <cstdlib>

#include "fuzz_support.h"
#include "ipress/audio/wav.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace ipress;
  const std::string path = fuzz::write_input("input.wav", data, size);
  audio::Audio a;
  if (!fuzz::run_expecting_clean_errors(path, [&] { a = audio::read_wav(path); })) return 0;
  // What reads successfully is usable: a positive finite rate and at least one channel.
  if (!(a.sample_rate_hz > 0) || !std::isfinite(a.sample_rate_hz) || a.source_channels < 1) std::abort();
  return 0;
}
