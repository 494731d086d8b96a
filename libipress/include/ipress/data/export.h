#pragma once
// `ipress export`: what the wrist camera saw and the fingertip microphone heard in one episode, as
// files a person can open: an mp4 (OpenCV VideoWriter, fourcc mp4v, at the control rate, 10 fps)
// and a 24-bit mono WAV at the mic rate (audio/wav.h), both starting at step 0 (the mic pre-roll is
// dropped, so sound and picture line up; with_preroll keeps it in the WAV).
// Outputs are written to a temporary name and renamed when complete.
#include <cstdint>
#include <string>
#include <vector>

namespace ipress::data {

struct ExportOptions {
  int64_t episode = 0;      // index K of demo_K / rollout_K
  std::string video_path;   // "" = no video
  std::string wav_path;     // "" = no audio
  bool with_preroll = false;
};

struct ExportSummary {
  std::string episode;
  int64_t frames = 0, audio_samples = 0;
};

/// Throws ipress::Error for a bad file (validated first), an episode index that is not in it, no
/// output requested, or an output that cannot be written.
ExportSummary export_episode(const std::string& dataset_path, const ExportOptions& options);

/// Reopens a video with cv::VideoCapture and decodes every frame (to check an export).
struct VideoProbe {
  int64_t frames = 0;  // frames actually decoded
  int width = 0, height = 0;
  double fps = 0;
};
VideoProbe probe_video(const std::string& path);

}  // namespace ipress::data
