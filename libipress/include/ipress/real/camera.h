#pragma once
// The wrist camera through OpenCV's VideoCapture: a V4L2 device ("/dev/video0", or an index "0")
// or, through the same code, a video file (the tests, replays). Frames are converted to the
// dataset's image: centre-cropped to the output's aspect ratio, resized (area averaging when
// shrinking), BGR -> RGB, row 0 = top (cell/cell.h Observation::rgb).
// start() runs a grabber thread that keeps only the newest frame with its host receive time, so a
// control tick takes the latest image without waiting for the next one; read_next() reads frames
// one by one instead (files). The grabber plays a file at its recorded frame rate, as a live
// camera would deliver it.
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace ipress::real {

struct CameraConfig {
  std::string device = "/dev/video0";
  int capture_width = 640, capture_height = 480;  // asked of a live device (it may choose another)
  double capture_fps = 30;
  int out_height = 240, out_width = 320;          // the dataset's image size
};

struct CameraFrame {
  std::vector<uint8_t> rgb;  // (out_height, out_width, 3)
  int64_t index = -1;        // frames grabbed before this one
  double time_s = 0;         // host steady clock when the frame was read
};

/// Centre crop of a (h, w, 3) BGR image to out_w/out_h's aspect ratio, resized to out_h x out_w, as RGB.
void to_dataset_image(const uint8_t* bgr, int h, int w, int out_h, int out_w, std::vector<uint8_t>& rgb);

class Camera {
 public:
  /// Opens the device or file; ipress::Error naming it if it cannot be opened or gives no frame.
  explicit Camera(const CameraConfig& config);
  ~Camera();
  Camera(const Camera&) = delete;
  Camera& operator=(const Camera&) = delete;

  /// What the device delivers (after its own choice of mode).
  int width() const { return width_; }
  int height() const { return height_; }
  double fps() const { return fps_; }
  const CameraConfig& config() const { return cfg_; }

  /// The next frame (blocking); false at the end of a file or on a device error.
  bool read_next(CameraFrame& frame);
  /// Starts the grabber thread (then use latest(), not read_next()).
  void start();
  /// The newest frame of the grabber; false before the first one.
  bool latest(CameraFrame& frame) const;
  bool ok() const;
  std::string error() const;

 private:
  void grab_loop();
  struct Impl;
  std::unique_ptr<Impl> impl_;
  CameraConfig cfg_;
  bool is_device_ = false;  // a file is played at its own frame rate by the grabber
  int width_ = 0, height_ = 0;
  double fps_ = 0;
  mutable std::mutex mutex_;
  CameraFrame latest_;
  int64_t grabbed_ = 0;
  std::string error_;
  std::atomic<bool> quit_{false};
  std::thread thread_;
};

}  // namespace ipress::real
