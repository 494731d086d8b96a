// ipress export: one episode's camera video (mp4) and microphone audio (wav) (data/export.h).
#include <cstdio>

#include "commands.h"
#include "ipress/data/export.h"

namespace ipress::apps {

void add_export_command(CLI::App& app) {
  auto path = std::make_shared<std::string>();
  auto opt = std::make_shared<data::ExportOptions>();
  CLI::App* sub = app.add_subcommand("export", "write one episode's camera video and microphone audio");
  sub->add_option("file", *path, "ipress HDF5 file (demos or rollouts)")->required();
  sub->add_option("--episode", opt->episode, "episode index K (demo_K / rollout_K)")->capture_default_str();
  sub->add_option("--video", opt->video_path, "output mp4 (wrist camera at the control rate)");
  sub->add_option("--wav", opt->wav_path, "output wav (fingertip microphone, 48 kHz, 24 bit)");
  sub->add_flag("--with-preroll", opt->with_preroll, "keep the mic pre-roll before step 0 in the wav");
  sub->callback([path, opt]() {
    const data::ExportSummary s = data::export_episode(*path, *opt);
    std::printf("%s: %lld frames, %lld audio samples\n", s.episode.c_str(), static_cast<long long>(s.frames),
                static_cast<long long>(s.audio_samples));
  });
}

}  // namespace ipress::apps
