// ipress spectrogram: the AST input of a recording (audio/spectrogram.h) as HDF5 and/or PNG.
#include <cstdio>
#include <memory>
#include <string>

#include "commands.h"
#include "ipress/runs/spectrogram.h"

namespace ipress::apps {

void add_spectrogram_command(CLI::App& app) {
  struct Args {
    std::string in, out, png;
    audio::SpectrogramOptions options;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand("spectrogram", "compute the AST input of a WAV recording");
  sub->add_option("input", a->in, "sound file (WAV; channel 0 is used, any sample rate)")->required();
  sub->add_option("--out", a->out, "HDF5 output: dataset /fbank (frames x 128, float32)");
  sub->add_option("--png", a->png, "PNG picture (time on x, low frequencies at the bottom)");
  sub->add_option("--target-frames", a->options.target_frames,
                  "pad (zeros in the log domain) or crop to N frames; 0 keeps all")
      ->capture_default_str();
  sub->add_option("--mean", a->options.stats.mean, "normalisation mean (AudioSet's by default)")->capture_default_str();
  sub->add_option("--std", a->options.stats.std, "normalisation std (x - mean) / (2 std)")->capture_default_str();
  sub->callback([a]() {
    const audio::Spectrogram s = runs::spectrogram_file(a->in, a->out, a->png, a->options);
    std::printf("%s: %d frames x %d mel bins (%d computed at 16 kHz from %.0f Hz), mean %.7g, std %.7g\n",
                a->in.c_str(), s.frames, s.bins, s.frames_computed, s.source_sample_rate_hz, s.stats.mean,
                s.stats.std);
  });
}

}  // namespace ipress::apps
