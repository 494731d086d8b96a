#include "ipress/real/cell_tools.h"

#include <chrono>
#include <thread>

#include "ipress/base/error.h"

namespace ipress::real {
namespace {

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

const char* safety_name(int s) {
  switch (s) {
    case 1: return "normal";
    case 2: return "reduced";
    case 3: return "PROTECTIVE STOP";
    case 4: return "recovery";
    case 5: return "SAFEGUARD STOP";
    case 6: return "SYSTEM EMERGENCY STOP";
    case 7: return "ROBOT EMERGENCY STOP";
    case 8: return "VIOLATION";
    case 9: return "FAULT";
    default: return "other";
  }
}

const char* robot_mode_name(int m) {
  switch (m) {
    case 3: return "power off";
    case 4: return "power on";
    case 5: return "idle";
    case 7: return "running";
    default: return "other";
  }
}

UrArmConfig passive(UrArmConfig a) {
  a.send_program = false;
  return a;
}

}  // namespace

bool check_cell(const RealCellConfig& c, std::FILE* out, double listen_s) {
  bool all = true;
  auto report = [&](const char* what, const std::function<std::string()>& fn) {
    try {
      std::fprintf(out, "%-7s %s\n", what, fn().c_str());
    } catch (const std::exception& e) {
      std::fprintf(out, "%-7s FAILED: %s\n", what, e.what());
      all = false;
    }
    std::fflush(out);
  };
  report("arm", [&] {
    UrArm arm(passive(c.arm));
    if (!arm.wait_for_data(c.arm.timeout_s)) throw Error(c.arm.host + ": no RTDE data");
    const ArmSample s = arm.latest();
    char b[512];
    std::snprintf(b, sizeof b,
                  "%s:%d controller %s, robot mode %d (%s), safety %d (%s), TCP [%.4f %.4f %.4f] m, "
                  "force [%.2f %.2f %.2f] N, outputs %s",
                  c.arm.host.c_str(), c.arm.rtde_port, arm.controller_version().text().c_str(), s.robot_mode,
                  robot_mode_name(s.robot_mode), s.safety, safety_name(s.safety), s.tcp_pose[0], s.tcp_pose[1],
                  s.tcp_pose[2], s.tcp_force[0], s.tcp_force[1], s.tcp_force[2],
                  arm.output_names()[4].c_str());
    return std::string(b);
  });
  report("camera", [&] {
    Camera cam(c.camera);
    cam.start();
    const double t0 = now_s();
    CameraFrame first, last;
    while (now_s() < t0 + listen_s && cam.ok()) {
      CameraFrame f;
      if (cam.latest(f)) (first.index < 0 ? first : last) = f;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    if (first.index < 0) throw Error(c.camera.device + ": no frame within " + std::to_string(listen_s) + " s");
    const double measured =
        last.index > first.index ? (last.index - first.index) / (last.time_s - first.time_s) : 0.0;
    char b[256];
    std::snprintf(b, sizeof b, "%s %dx%d at %.1f fps reported, %.1f fps measured, stored as %dx%d (HxW)",
                  c.camera.device.c_str(), cam.width(), cam.height(), cam.fps(), measured, c.camera.out_height,
                  c.camera.out_width);
    return std::string(b);
  });
  report("mic", [&] {
    AlsaMicConfig m = c.mic;
    m.stop_after_frames = static_cast<int64_t>(listen_s * m.rate_hz);
    m.ring_s = std::max(1.0, listen_s + 1);
    AlsaMic mic(m);
    if (!mic.wait_for(m.stop_after_frames, listen_s + 2)) throw Error(m.device + ": " + (mic.ok() ? "no samples" : mic.error()));
    std::vector<float> s;
    mic.copy(0, m.stop_after_frames, s);
    char b[256];
    std::snprintf(b, sizeof b, "%s %d Hz, level %.1f dBFS over %.1f s, %lld overruns", m.device.c_str(), m.rate_hz,
                  level_dbfs(s), listen_s, static_cast<long long>(mic.overruns()));
    return std::string(b);
  });
  report("button", [&] {
    SerialButton b(c.button);
    const int64_t l0 = b.stats().lines;
    const double t0 = now_s();
    std::this_thread::sleep_for(std::chrono::duration<double>(listen_s));
    const ButtonStats st = b.stats();
    char s[512];
    std::snprintf(s, sizeof s, "%s '%s', contact %d, reported %d, %.0f lines/s, %lld bad lines%s", c.button.device.c_str(),
                  st.hello.c_str(), b.contact_at(now_s()), b.reported_at(now_s()),
                  (st.lines - l0) / (now_s() - t0), static_cast<long long>(st.bad_lines),
                  b.ok() ? "" : (", " + b.error()).c_str());
    return std::string(s);
  });
  return all;
}

RealCellConfig teach_cell(RealCellConfig c, const std::function<void()>& wait_for_operator, std::FILE* out,
                          double margin_m, double press_depth_m) {
  UrArm arm(passive(c.arm));
  if (!arm.wait_for_data(c.arm.timeout_s)) throw Error("cell-teach: " + c.arm.host + ": no RTDE data");
  std::fprintf(out,
               "cell-teach: connected to %s (controller %s). Put the robot in freedrive and rest the fingertip on the "
               "centre of the button's cap, without pressing it; then press Enter.\n",
               c.arm.host.c_str(), arm.controller_version().text().c_str());
  std::fflush(out);
  wait_for_operator();
  const ArmSample s = arm.latest();
  if (!arm.link_ok()) throw Error("cell-teach: " + arm.link_error());
  if (s.safety_stopped()) throw Error("cell-teach: the robot reports safety state " + std::to_string(s.safety));
  c.button_top_m = {s.tcp_pose[0], s.tcp_pose[1], s.tcp_pose[2]};
  const double half = c.start_half_xy_m + margin_m;
  c.workspace_min_m = {c.button_top_m[0] - half, c.button_top_m[1] - half, c.button_top_m[2] - press_depth_m};
  c.workspace_max_m = {c.button_top_m[0] + half, c.button_top_m[1] + half,
                       c.button_top_m[2] + c.start_max_height_m + margin_m};
  c.taught = true;
  std::fprintf(out, "cell-teach: button top at [%.4f %.4f %.4f] m; workspace box [%.4f %.4f %.4f] .. [%.4f %.4f %.4f] m\n",
               c.button_top_m[0], c.button_top_m[1], c.button_top_m[2], c.workspace_min_m[0], c.workspace_min_m[1],
               c.workspace_min_m[2], c.workspace_max_m[0], c.workspace_max_m[1], c.workspace_max_m[2]);
  validate_real_cell_config(c, "cell-teach");
  return c;
}

}  // namespace ipress::real
