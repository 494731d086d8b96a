#include "ipress/real/camera.h"

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <chrono>
#include <cstdlib>

#include "ipress/base/error.h"

namespace ipress::real {
namespace {

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

bool is_index(const std::string& s) { return !s.empty() && s.find_first_not_of("0123456789") == std::string::npos; }

}  // namespace

struct Camera::Impl {
  cv::VideoCapture cap;
  cv::Mat bgr;
};

void to_dataset_image(const uint8_t* bgr, int h, int w, int out_h, int out_w, std::vector<uint8_t>& rgb) {
  if (h < 1 || w < 1 || out_h < 1 || out_w < 1) throw Error("camera: empty image");
  const cv::Mat in(h, w, CV_8UC3, const_cast<uint8_t*>(bgr));
  // the largest centred window with the output's aspect ratio
  int cw = w, ch = h;
  if (static_cast<int64_t>(w) * out_h > static_cast<int64_t>(h) * out_w) cw = static_cast<int>(static_cast<int64_t>(h) * out_w / out_h);
  else ch = static_cast<int>(static_cast<int64_t>(w) * out_h / out_w);
  const cv::Mat crop = in(cv::Rect((w - cw) / 2, (h - ch) / 2, cw, ch));
  cv::Mat sized;
  cv::resize(crop, sized, cv::Size(out_w, out_h), 0, 0, cw >= out_w ? cv::INTER_AREA : cv::INTER_LINEAR);
  rgb.resize(static_cast<size_t>(out_h) * out_w * 3);
  cv::Mat out(out_h, out_w, CV_8UC3, rgb.data());
  cv::cvtColor(sized, out, cv::COLOR_BGR2RGB);
}

Camera::Camera(const CameraConfig& config) : impl_(std::make_unique<Impl>()), cfg_(config) {
  const std::string& dev = cfg_.device;
  if (cfg_.out_height < 16 || cfg_.out_width < 16) throw Error(dev + ": camera output size must be at least 16x16");
  bool opened = false;
  if (is_index(dev)) {
    opened = impl_->cap.open(std::atoi(dev.c_str()), cv::CAP_V4L2);
  } else if (dev.rfind("/dev/video", 0) == 0) {
    opened = impl_->cap.open(dev, cv::CAP_V4L2);
  } else {
    opened = impl_->cap.open(dev, cv::CAP_ANY);
  }
  if (!opened) throw Error(dev + ": cannot open the camera (OpenCV VideoCapture)");
  is_device_ = is_index(dev) || dev.rfind("/dev/video", 0) == 0;
  if (is_device_) {
    impl_->cap.set(cv::CAP_PROP_FRAME_WIDTH, cfg_.capture_width);
    impl_->cap.set(cv::CAP_PROP_FRAME_HEIGHT, cfg_.capture_height);
    impl_->cap.set(cv::CAP_PROP_FPS, cfg_.capture_fps);
    impl_->cap.set(cv::CAP_PROP_BUFFERSIZE, 1);  // the newest frame, not a queue of old ones
  }
  width_ = static_cast<int>(impl_->cap.get(cv::CAP_PROP_FRAME_WIDTH));
  height_ = static_cast<int>(impl_->cap.get(cv::CAP_PROP_FRAME_HEIGHT));
  fps_ = impl_->cap.get(cv::CAP_PROP_FPS);
  if (width_ <= 0 || height_ <= 0) throw Error(dev + ": the camera reports no frame size");
}

Camera::~Camera() {
  quit_ = true;
  if (thread_.joinable()) thread_.join();
}

bool Camera::read_next(CameraFrame& frame) {
  if (!impl_->cap.read(impl_->bgr) || impl_->bgr.empty()) return false;
  const double t = now_s();
  cv::Mat bgr = impl_->bgr;
  if (bgr.type() != CV_8UC3) {
    cv::Mat conv;
    if (bgr.channels() == 1) cv::cvtColor(bgr, conv, cv::COLOR_GRAY2BGR);
    else bgr.convertTo(conv, CV_8UC3);
    bgr = conv;
  }
  if (!bgr.isContinuous()) bgr = bgr.clone();
  to_dataset_image(bgr.data, bgr.rows, bgr.cols, cfg_.out_height, cfg_.out_width, frame.rgb);
  frame.index = grabbed_++;
  frame.time_s = t;
  return true;
}

void Camera::start() {
  if (thread_.joinable()) return;
  thread_ = std::thread([this] { grab_loop(); });
}

void Camera::grab_loop() {
  CameraFrame f;
  const auto start = std::chrono::steady_clock::now();
  const double period = fps_ > 0 ? 1.0 / fps_ : 1.0 / 30;
  while (!quit_) {
    if (!is_device_)
      std::this_thread::sleep_until(start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                std::chrono::duration<double>(period * static_cast<double>(grabbed_))));
    if (!read_next(f)) {
      std::lock_guard<std::mutex> lock(mutex_);
      error_ = cfg_.device + ": the camera stopped delivering frames";
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    latest_ = f;
  }
}

bool Camera::latest(CameraFrame& frame) const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (latest_.index < 0) return false;
  frame = latest_;
  return true;
}

bool Camera::ok() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return error_.empty();
}

std::string Camera::error() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return error_;
}

}  // namespace ipress::real
