#pragma once
// Test helper: every device of a real cell on this machine's real interfaces, for the RealCell
// tests, `ipress cell-check` / `collect --cell` tests and bench/bm_real_cell.cpp:
//   arm     the loopback RTDE server (rtde_test_server.h), its TCP above a button whose cap top
//           is a spring (surface_z_m) at button_top;
//   button  a firmware thread on a pseudo-terminal pair that reports, at 100 Hz and on every edge,
//           contact = the server's TCP at least travel_m below the cap top (the press);
//   mic     ALSA's file plugin over a null slave reading a raw S32 file (a 1-kHz tone), through
//           ~/.asoundrc in a scratch HOME, paced to the wall clock;
//   camera  a video file written with cv::VideoWriter (played at its frame rate).
// The config it returns is taught (button top, workspace box) and valid.
#include <fcntl.h>
#include <poll.h>
#include <stdlib.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <opencv2/videoio.hpp>
#include <string>
#include <thread>

#include "ipress/real/real_cell.h"
#include "ipress/real/serial_button.h"
#include "rtde_test_server.h"

namespace ipress::testing {

class FakeRealCell {
 public:
  static constexpr double kTopZ = 0.10;           // cap top, base frame
  static constexpr double kTravelM = 0.002;       // contact closes this far below the top
  struct Options {
    int video_seconds = 40;
    int audio_seconds = 60;
    RtdeTestServerOptions server;
  };

  explicit FakeRealCell(const std::string& dir) : FakeRealCell(dir, Options()) {}
  FakeRealCell(const std::string& dir, Options o) : dir_(dir) {
    std::filesystem::create_directories(dir);
    o.server.start_pos = {0.30, -0.20, kTopZ + 0.03};
    o.server.surface_z_m = kTopZ;
    o.server.surface_stiffness_n_per_m = 2000;  // fingertip + button: 4 N at the 2-mm contact
    server_ = std::make_unique<RtdeTestServer>(o.server);
    write_audio(o.audio_seconds);
    write_video(o.video_seconds);
    master_ = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);  // a full pty drops lines, never blocks
    grantpt(master_);
    unlockpt(master_);
    slave_ = ptsname(master_);
    firmware_ = std::thread([this] { firmware(); });
  }
  ~FakeRealCell() {
    quit_ = true;
    firmware_.join();
    ::close(master_);
  }

  RtdeTestServer& server() { return *server_; }
  const std::string& button_device() const { return slave_; }
  int64_t button_lines() const { return lines_.load(); }

  real::RealCellConfig config() const {
    real::RealCellConfig c;
    c.arm.host = "127.0.0.1";
    c.arm.rtde_port = server_->rtde_port();
    c.arm.script_port = server_->script_port();
    c.arm.timeout_s = 1.0;
    c.camera.device = dir_ + "/wrist.avi";
    c.camera.out_height = 24;
    c.camera.out_width = 32;
    c.mic.device = "ipress_fake_mic";
    c.mic.realtime_pace = true;
    c.button.device = slave_;
    c.button.hold_s = 3.0;
    c.taught = true;
    c.button_top_m = {0.30, -0.20, kTopZ};
    c.start_half_xy_m = 0.005;
    c.start_min_height_m = 0.01;
    c.start_max_height_m = 0.015;
    c.workspace_min_m = {0.27, -0.23, kTopZ - 0.01};
    c.workspace_max_m = {0.33, -0.17, kTopZ + 0.05};
    c.settle_s = 0.25;
    return c;
  }

 private:
  // The audio file and ~/.asoundrc live in one directory per process: ALSA reads its
  // configuration once, at its first open, from $HOME.
  static void write_audio(int seconds) {
    static const int written = [seconds] {
      const std::string d = (std::filesystem::temp_directory_path() / ("ipress_fake_mic_" + std::to_string(getpid()))).string();
      std::filesystem::create_directories(d);
      const std::string raw = d + "/mic.raw";
      std::ofstream f(raw, std::ios::binary);
      for (int64_t i = 0; i < int64_t(seconds) * 48000; ++i) {
        const int32_t k = static_cast<int32_t>(std::lround(0.1 * 8388607 * std::sin(2 * M_PI * 1000 * i / 48000.0)));
        const int32_t w = k * 256;
        f.write(reinterpret_cast<const char*>(&w), 4);
      }
      std::ofstream rc(d + "/.asoundrc");
      rc << "pcm.ipress_fake_mic { type file slave.pcm null file \"/dev/null\" infile \"" << raw << "\" format raw }\n";
      rc.close();
      setenv("HOME", d.c_str(), 1);
      setenv("XDG_CONFIG_HOME", d.c_str(), 1);
      std::atexit([] {
        std::error_code ec;
        std::filesystem::remove_all(std::filesystem::temp_directory_path() / ("ipress_fake_mic_" + std::to_string(getpid())), ec);
      });
      return 1;
    }();
    (void)written;
  }
  /// The scratch HOME whose .asoundrc defines ipress_fake_mic (for child processes).
  static std::string alsa_home() {
    return (std::filesystem::temp_directory_path() / ("ipress_fake_mic_" + std::to_string(getpid()))).string();
  }
  void write_video(int seconds) {
    cv::VideoWriter w(dir_ + "/wrist.avi", cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30, cv::Size(64, 48));
    for (int i = 0; i < seconds * 30; ++i) {
      cv::Mat m(48, 64, CV_8UC3, cv::Scalar(40 + i % 100, 90, 160));
      w.write(m);
    }
  }
  void send(const real::ButtonLine& l) {
    const std::string s = real::format_button_line(l);
    if (::write(master_, s.data(), s.size()) > 0) ++lines_;
  }
  // The firmware: hello on '?', status every 10 ms, edges at once (sampled at 1 kHz).
  void firmware() {
    const auto t0 = std::chrono::steady_clock::now();
    int contact = 0;
    int64_t next_status_us = 0;
    while (!quit_) {
      pollfd p{master_, POLLIN, 0};
      const int r = poll(&p, 1, 1);
      if (r > 0 && (p.revents & POLLHUP) && !(p.revents & POLLIN))
        std::this_thread::sleep_for(std::chrono::milliseconds(1));  // no reader on the slave side yet
      if (r > 0 && (p.revents & POLLIN)) {
        char b[64];
        const ssize_t n = ::read(master_, b, sizeof b);
        if (n > 0 && std::string(b, size_t(n)).find('?') != std::string::npos) {
          real::ButtonLine h;
          h.kind = 'H';
          h.text = "IPB1 fake-firmware";
          send(h);
        }
      }
      const int64_t us = std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t0).count();
      real::ButtonLine l;
      l.mcu_us = static_cast<uint32_t>(us);
      const int c = server_->position()[2] <= kTopZ - kTravelM ? 1 : 0;
      if (c != contact) {
        contact = c;
        l.kind = 'E';
        l.contact = c;
        send(l);
      }
      if (us >= next_status_us) {
        l.kind = 'S';
        l.contact = contact;
        send(l);
        next_status_us = us + 10000;
      }
    }
  }

  std::string dir_;
  std::unique_ptr<RtdeTestServer> server_;
  int master_ = -1;
  std::string slave_;
  std::thread firmware_;
  std::atomic<bool> quit_{false};
  std::atomic<int64_t> lines_{0};
};

}  // namespace ipress::testing
