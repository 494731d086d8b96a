// The wrist camera's VideoCapture path on a video file this test writes with cv::VideoWriter
// (mp4v): frame order, the centre crop to the dataset's aspect ratio (the green side bands must
// be cut away), the resize, BGR -> RGB, the paced grabber thread, and a missing device.
#include "ipress/real/camera.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <thread>

#include "ipress/base/error.h"
#include "support/error_of.h"
#include "support/temp_dir.h"

using namespace ipress;
using namespace ipress::real;
using ipress::testing::error_of;
using ipress::testing::TempDir;

namespace {

// Frame i: 48x80, 8-px green bands left and right (outside the 4:3 centre), then colour A(i) on
// the left half of the centre and B on the right half. Colours as RGB.
cv::Vec3i colour_a(int i) { return {20 + 25 * (i % 9), 100, 200 - 20 * (i % 9)}; }
const cv::Vec3i kB = {230, 220, 30};

std::string write_video(const TempDir& dir, int frames, double fps) {
  const std::string path = dir.file("wrist.mp4");
  cv::VideoWriter w(path, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, cv::Size(80, 48));
  EXPECT_TRUE(w.isOpened());
  for (int i = 0; i < frames; ++i) {
    cv::Mat m(48, 80, CV_8UC3);
    auto bgr = [](cv::Vec3i rgb) { return cv::Scalar(rgb[2], rgb[1], rgb[0]); };
    m.setTo(cv::Scalar(0, 255, 0));
    m(cv::Rect(8, 0, 32, 48)).setTo(bgr(colour_a(i)));
    m(cv::Rect(40, 0, 32, 48)).setTo(bgr(kB));
    w.write(m);
  }
  return path;
}

int max_diff(const std::vector<uint8_t>& rgb, int w, int y, int x, cv::Vec3i want) {
  int d = 0;
  for (int c = 0; c < 3; ++c) d = std::max(d, std::abs(int(rgb[(size_t(y) * w + x) * 3 + c]) - want[c]));
  return d;
}

}  // namespace

TEST(RealCamera, ReadsAFileCropsToTheAspectAndConvertsToRgb) {
  TempDir dir;
  const std::string path = write_video(dir, 8, 30);
  CameraConfig c;
  c.device = path;
  c.out_height = 24;
  c.out_width = 32;
  Camera cam(c);
  EXPECT_EQ(cam.width(), 80);
  EXPECT_EQ(cam.height(), 48);
  EXPECT_NEAR(cam.fps(), 30, 0.01);
  CameraFrame f;
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE(cam.read_next(f)) << i;
    ASSERT_EQ(f.rgb.size(), 24u * 32 * 3);
    EXPECT_EQ(f.index, i);
    // mp4v is lossy: within 14 levels away from the colour edges
    EXPECT_LE(max_diff(f.rgb, 32, 12, 0, colour_a(i)), 14) << "left edge, frame " << i;  // no green band
    EXPECT_LE(max_diff(f.rgb, 32, 12, 6, colour_a(i)), 14) << i;
    EXPECT_LE(max_diff(f.rgb, 32, 3, 26, kB), 14) << i;
    EXPECT_LE(max_diff(f.rgb, 32, 20, 31, kB), 14) << "right edge, frame " << i;
  }
  EXPECT_FALSE(cam.read_next(f));  // end of file
}

TEST(RealCamera, DatasetImageOfAKnownArray) {
  // 2x4 BGR image -> centre 2x2 window (aspect 1:1) -> 1x1 = the mean of the middle columns
  const std::vector<uint8_t> bgr = {0, 0, 0,   10, 20, 30,  30, 40, 50,  0, 0, 0,
                                    0, 0, 0,   50, 60, 70,  70, 80, 90,  0, 0, 0};
  std::vector<uint8_t> rgb;
  to_dataset_image(bgr.data(), 2, 4, 1, 1, rgb);
  ASSERT_EQ(rgb.size(), 3u);
  EXPECT_EQ(rgb[0], 60);  // R = mean of 30, 50, 70, 90
  EXPECT_EQ(rgb[1], 50);
  EXPECT_EQ(rgb[2], 40);
}

TEST(RealCamera, TheGrabberKeepsTheNewestFrame) {
  TempDir dir;
  const std::string path = write_video(dir, 20, 100);
  CameraConfig c;
  c.device = path;
  c.out_height = 24;
  c.out_width = 32;
  Camera cam(c);
  cam.start();
  CameraFrame f;
  int64_t last = -1;
  double last_t = 0;
  for (int k = 0; k < 400 && cam.ok(); ++k) {
    if (cam.latest(f)) {
      EXPECT_GE(f.index, last);
      EXPECT_GE(f.time_s, last_t);
      last = f.index;
      last_t = f.time_s;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(last, 19);  // every frame was grabbed, the newest kept
  EXPECT_FALSE(cam.ok());
  EXPECT_NE(cam.error().find("stopped delivering frames"), std::string::npos);
  EXPECT_LE(max_diff(f.rgb, 32, 12, 6, colour_a(19)), 14);
}

TEST(RealCamera, AMissingDeviceIsAClearError) {
  CameraConfig c;
  c.device = "/dev/video97";
  const std::string e = error_of([&] { Camera cam(c); });
  EXPECT_NE(e.find("/dev/video97: cannot open the camera"), std::string::npos) << e;
}
