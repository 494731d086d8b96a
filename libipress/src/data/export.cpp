#include "ipress/data/export.h"

#include <algorithm>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "ipress/audio/wav.h"
#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"
#include "ipress/data/dataset.h"

namespace fs = std::filesystem;

namespace ipress::data {
namespace {

void write_video(const DatasetReader& r, const std::string& name, const std::string& path, double fps, int64_t& frames) {
  const EpisodeMeta m = r.meta(name);
  // dir/out.tmp.mp4: OpenCV chooses the container from the extension
  AtomicOutput out(path, "export", AtomicOutput::TmpName::BeforeExtension);
  const std::string tmp = out.tmp().string();
  const int H = static_cast<int>(m.image_height), W = static_cast<int>(m.image_width);
  cv::VideoWriter writer(tmp, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, cv::Size(W, H), true);
  if (!writer.isOpened()) throw Error(path + ": cannot open a video writer (mp4v; directory missing or not writable?)");
  cv::Mat bgr;
  for (int64_t t = 0; t < m.num_samples; ++t) {
    std::vector<uint8_t> rgb = r.frames(name, t, 1);
    cv::Mat frame(H, W, CV_8UC3, rgb.data());
    cv::cvtColor(frame, bgr, cv::COLOR_RGB2BGR);
    writer.write(bgr);
  }
  writer.release();
  frames = m.num_samples;
  out.commit();
}

void write_wav(const DatasetReader& r, const std::string& name, const std::string& path, bool with_preroll,
               int64_t& samples) {
  const h5::Dataset mic = r.episode_group(name).open_dataset("audio/mic");
  std::vector<float> all = mic.read<float>();
  const int64_t pre = with_preroll ? 0 : mic.attr_int("preroll_samples");
  all.erase(all.begin(), all.begin() + pre);
  // samples are k / 2^23 already, so 24-bit PCM stores them exactly (temp name + rename inside)
  audio::write_wav(path, all, mic.attr_double("rate_hz"), audio::WavFormat::Pcm24);
  samples = static_cast<int64_t>(all.size());
}

}  // namespace

ExportSummary export_episode(const std::string& dataset_path, const ExportOptions& opt) {
  if (opt.video_path.empty() && opt.wav_path.empty()) throw Error("export: nothing to do (give --video and/or --wav)");
  validate_dataset(dataset_path);
  const DatasetReader r(dataset_path);
  const std::string name = episode_name(r.info().kind, opt.episode);
  if (std::find(r.episodes().begin(), r.episodes().end(), name) == r.episodes().end())
    throw Error(dataset_path + ": no episode " + name + " (the file has " + std::to_string(r.episodes().size()) +
                " episodes, indices 0.." + std::to_string(static_cast<int64_t>(r.episodes().size()) - 1) + ")");
  ExportSummary s;
  s.episode = name;
  if (!opt.video_path.empty()) write_video(r, name, opt.video_path, r.info().control_rate_hz, s.frames);
  if (!opt.wav_path.empty()) write_wav(r, name, opt.wav_path, opt.with_preroll, s.audio_samples);
  return s;
}

VideoProbe probe_video(const std::string& path) {
  cv::VideoCapture cap(path);
  if (!cap.isOpened()) throw Error(path + ": cannot open as a video");
  VideoProbe p;
  p.width = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_WIDTH));
  p.height = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_HEIGHT));
  p.fps = cap.get(cv::CAP_PROP_FPS);
  cv::Mat frame;
  while (cap.read(frame)) ++p.frames;
  return p;
}

}  // namespace ipress::data
