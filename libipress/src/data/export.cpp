#include "ipress/data/export.h"

#include <sndfile.h>

#include <algorithm>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "ipress/core/error.h"
#include "ipress/data/dataset.h"

namespace fs = std::filesystem;

namespace ipress::data {
namespace {

// "dir/out.mp4" -> "dir/out.tmp.mp4" (the container is chosen from the extension).
std::string temp_name(const std::string& path) {
  const fs::path p(path);
  return (p.parent_path() / (p.stem().string() + ".tmp" + p.extension().string())).string();
}

void rename_into_place(const std::string& tmp, const std::string& path) {
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw Error(path + ": cannot rename the finished file into place");
  }
}

void write_video(const DatasetReader& r, const std::string& name, const std::string& path, double fps, int64_t& frames) {
  const EpisodeMeta m = r.meta(name);
  const std::string tmp = temp_name(path);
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
  rename_into_place(tmp, path);
}

void write_wav(const DatasetReader& r, const std::string& name, const std::string& path, bool with_preroll,
               int64_t& samples) {
  const h5::Dataset mic = r.episode_group(name).open_dataset("audio/mic");
  const std::vector<float> all = mic.read<float>();
  const int64_t pre = with_preroll ? 0 : mic.attr_int("preroll_samples");
  const int rate = static_cast<int>(std::lround(mic.attr_double("rate_hz")));
  const std::string tmp = path + ".tmp";
  SF_INFO info{};
  info.samplerate = rate;
  info.channels = 1;
  info.format = SF_FORMAT_WAV | SF_FORMAT_PCM_24;
  SNDFILE* f = sf_open(tmp.c_str(), SFM_WRITE, &info);
  if (f == nullptr) throw Error(path + ": cannot create WAV: " + sf_strerror(nullptr));
  // samples are k / 2^23 already; no clipping or rescaling by libsndfile
  sf_command(f, SFC_SET_NORM_FLOAT, nullptr, SF_TRUE);
  const sf_count_t n = static_cast<sf_count_t>(all.size()) - pre;
  const sf_count_t written = n > 0 ? sf_write_float(f, all.data() + pre, n) : 0;
  const int close_status = sf_close(f);
  if (written != std::max<sf_count_t>(n, 0) || close_status != 0) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw Error(path + ": error while writing the WAV (disk full?)");
  }
  samples = std::max<sf_count_t>(n, 0);
  rename_into_place(tmp, path);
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

}  // namespace ipress::data
