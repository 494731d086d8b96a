// RealCellConfig's JSON (real/real_cell.h): one list of fields per section, used both ways.
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "ipress/base/error.h"
#include "ipress/real/real_cell.h"

namespace ipress::real {
namespace {

using json = nlohmann::json;

// Writes a field into j, or reads it from j (when present) naming where on a wrong type; records
// the keys it knows so that unknown ones can be reported.
struct Binder {
  bool read;
  json& j;
  std::string where;
  std::set<std::string> known;

  template <class T>
  void operator()(const char* key, T& v) {
    known.insert(key);
    if (!read) {
      j[key] = v;
      return;
    }
    if (!j.contains(key)) return;
    const json& x = j.at(key);
    try {
      if constexpr (std::is_same_v<T, bool>) {
        if (!x.is_boolean()) throw std::string("expected true or false");
      } else if constexpr (std::is_same_v<T, std::string>) {
        if (!x.is_string()) throw std::string("expected a string");
      } else if constexpr (std::is_integral_v<T>) {
        if (!x.is_number_integer()) throw std::string("expected an integer");
      } else if constexpr (std::is_floating_point_v<T>) {
        if (!x.is_number()) throw std::string("expected a number");
      } else {
        if (!x.is_array() || x.size() != std::tuple_size<T>::value) throw std::string("expected an array of 3 numbers");
        for (const json& e : x)
          if (!e.is_number()) throw std::string("expected an array of 3 numbers");
      }
      v = x.get<T>();
    } catch (const std::string& why) {
      throw Error(where + "." + key + ": " + why + ", got " + x.dump());
    }
  }
  void finish() {
    if (!read) return;
    for (auto it = j.begin(); it != j.end(); ++it)
      if (!known.count(it.key())) throw Error(where + ": unknown key '" + it.key() + "'");
  }
};

json& section(bool read, json& root, const char* key, const std::string& where) {
  if (!read) return root[key] = json::object();
  if (!root.contains(key)) {
    static json empty;
    empty = json::object();
    return empty;
  }
  if (!root.at(key).is_object()) throw Error(where + "." + key + ": expected an object");
  return root.at(key);
}

void bind_all(bool read, json& root, RealCellConfig& c, const std::string& where) {
  {
    Binder b{read, section(read, root, "arm", where), where + ".arm", {}};
    b("host", c.arm.host);
    b("rtde_port", c.arm.rtde_port);
    b("script_port", c.arm.script_port);
    b("send_program", c.arm.send_program);
    b("rtde_frequency_hz", c.arm.rtde_frequency_hz);
    b("heartbeat_hz", c.arm.heartbeat_hz);
    b("timeout_s", c.arm.timeout_s);
    b("force_limit_n", c.arm.force_limit_n);
    b("register_base", c.arm.script.register_base);
    b("controller_period_s", c.arm.script.controller_period_s);
    b("stale_cycles", c.arm.script.stale_cycles);
    b("acceleration_mps2", c.arm.script.acceleration_mps2);
    b("program_max_speed_mps", c.arm.script.max_speed_mps);
    b.finish();
  }
  {
    Binder b{read, section(read, root, "camera", where), where + ".camera", {}};
    b("device", c.camera.device);
    b("capture_width", c.camera.capture_width);
    b("capture_height", c.camera.capture_height);
    b("capture_fps", c.camera.capture_fps);
    b("image_height", c.camera.out_height);
    b("image_width", c.camera.out_width);
    b.finish();
  }
  {
    Binder b{read, section(read, root, "mic", where), where + ".mic", {}};
    b("device", c.mic.device);
    b("rate_hz", c.mic.rate_hz);
    b("channels", c.mic.channels);
    b("channel", c.mic.channel);
    b("period_frames", c.mic.period_frames);
    b("ring_s", c.mic.ring_s);
    b("realtime_pace", c.mic.realtime_pace);
    b.finish();
  }
  {
    Binder b{read, section(read, root, "button", where), where + ".button", {}};
    b("device", c.button.device);
    b("baud", c.button.baud);
    b("hold_s", c.button.hold_s);
    b("timeout_s", c.button.timeout_s);
    b.finish();
  }
  Binder b{read, root, where, {"arm", "camera", "mic", "button"}};
  b("button_type", c.button_type);
  b("control_rate_hz", c.control_rate_hz);
  b("taught", c.taught);
  b("button_top_m", c.button_top_m);
  b("start_half_xy_m", c.start_half_xy_m);
  b("start_min_height_m", c.start_min_height_m);
  b("start_max_height_m", c.start_max_height_m);
  b("workspace_min_m", c.workspace_min_m);
  b("workspace_max_m", c.workspace_max_m);
  b("max_speed_mps", c.max_speed_mps);
  b("max_step_m", c.max_step_m);
  b("max_overruns", c.max_overruns);
  b("min_command_s", c.min_command_s);
  b("max_data_age_s", c.max_data_age_s);
  b("force_sign_z", c.force_sign_z);
  b("mic_preroll_s", c.mic_preroll_s);
  b("reach_tolerance_m", c.reach_tolerance_m);
  b("reset_timeout_s", c.reset_timeout_s);
  b("settle_s", c.settle_s);
  b("mic_resync_s", c.mic_resync_s);
  b.finish();
}

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

void validate_real_cell_config(const RealCellConfig& c, const std::string& src) {
  auto bad = [&](const std::string& what) { throw Error(src + ": " + what); };
  try {
    validate_ur_arm_config(c.arm);
  } catch (const Error& e) {
    bad(e.what());
  }
  if (!c.taught) bad("the cell is not taught (run `ipress cell-teach` to record the button's pose and the start box)");
  if (!(c.control_rate_hz > 0 && c.control_rate_hz <= 50)) bad("control_rate_hz must be in (0, 50]");
  const double spt = c.mic.rate_hz / c.control_rate_hz;
  if (std::abs(spt - std::round(spt)) > 1e-9) bad("mic.rate_hz must be a multiple of control_rate_hz");
  for (int i = 0; i < 3; ++i)
    if (!(c.workspace_min_m[i] < c.workspace_max_m[i])) bad("workspace_min_m must be below workspace_max_m on every axis");
  for (int i = 0; i < 3; ++i)
    if (!(c.button_top_m[i] >= c.workspace_min_m[i] && c.button_top_m[i] <= c.workspace_max_m[i]))
      bad("button_top_m lies outside the workspace box");
  if (!(c.start_half_xy_m >= 0 && c.start_min_height_m > 0 && c.start_max_height_m >= c.start_min_height_m))
    bad("the start box needs start_half_xy_m >= 0 and 0 < start_min_height_m <= start_max_height_m");
  const std::array<double, 3> lo = {c.button_top_m[0] - c.start_half_xy_m, c.button_top_m[1] - c.start_half_xy_m,
                                    c.button_top_m[2] + c.start_min_height_m};
  const std::array<double, 3> hi = {c.button_top_m[0] + c.start_half_xy_m, c.button_top_m[1] + c.start_half_xy_m,
                                    c.button_top_m[2] + c.start_max_height_m};
  for (int i = 0; i < 3; ++i)
    if (lo[i] < c.workspace_min_m[i] || hi[i] > c.workspace_max_m[i]) bad("the start box reaches outside the workspace box");
  if (!(c.max_speed_mps > 0 && c.max_speed_mps <= c.arm.script.max_speed_mps))
    bad("max_speed_mps must be in (0, program_max_speed_mps = " + num(c.arm.script.max_speed_mps) + "]");
  if (!(c.max_step_m > 0)) bad("max_step_m must be > 0");
  if (c.max_overruns < 1) bad("max_overruns must be >= 1");
  if (!(c.min_command_s > 0 && c.min_command_s < 1 / c.control_rate_hz)) bad("min_command_s must be in (0, one tick)");
  if (!(c.max_data_age_s > 0)) bad("max_data_age_s must be > 0");
  if (!(c.force_sign_z == 1 || c.force_sign_z == -1)) bad("force_sign_z must be 1 or -1");
  if (!(c.mic_preroll_s >= 3)) bad("mic_preroll_s must be >= 3 (the first 3-s audio window is full)");
  if (!(c.mic.ring_s >= c.mic_preroll_s + 2)) bad("the microphone ring must hold the pre-roll and 2 s more");
  if (!(c.reach_tolerance_m > 0 && c.reset_timeout_s > 0 && c.settle_s >= 0 && c.mic_resync_s > 0))
    bad("reach_tolerance_m, reset_timeout_s, mic_resync_s must be > 0 and settle_s >= 0");
  if (c.camera.out_height < 16 || c.camera.out_width < 16) bad("camera image size must be at least 16x16");
}

std::string real_cell_config_json(const RealCellConfig& config) {
  RealCellConfig c = config;
  json root = json::object();
  bind_all(false, root, c, "real cell");
  return root.dump(2);
}

RealCellConfig parse_real_cell_config(const std::string& text, const std::string& source) {
  json root;
  try {
    root = json::parse(text);
  } catch (const json::exception& e) {
    throw Error(source + ": not valid JSON (" + e.what() + ")");
  }
  if (!root.is_object()) throw Error(source + ": expected a JSON object");
  RealCellConfig c;
  bind_all(true, root, c, source);
  return c;
}

RealCellConfig load_real_cell_config(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot read the real cell's config file");
  std::stringstream s;
  s << in.rdbuf();
  return parse_real_cell_config(s.str(), path);
}

void apply_cell_url(const std::string& url, RealCellConfig& c) {
  const std::string scheme = "ur://";
  if (url.rfind(scheme, 0) != 0 || url.size() == scheme.size())
    throw Error("--cell: expected ur://HOST or ur://HOST:PORT, got '" + url + "'");
  std::string rest = url.substr(scheme.size());
  if (!rest.empty() && rest.back() == '/') rest.pop_back();
  const size_t colon = rest.rfind(':');
  if (colon != std::string::npos && rest.find(']') == std::string::npos) {
    const std::string port = rest.substr(colon + 1);
    if (port.empty() || port.find_first_not_of("0123456789") != std::string::npos || std::stoi(port) < 1 ||
        std::stoi(port) > 65535)
      throw Error("--cell: bad port in '" + url + "'");
    c.arm.rtde_port = std::stoi(port);
    rest = rest.substr(0, colon);
  }
  if (rest.empty()) throw Error("--cell: no host in '" + url + "'");
  c.arm.host = rest;
}

std::string real_cell_env_json(const RealCellConfig& config, const std::string& expert_json) {
  json env;
  env["kind"] = "real_cell";
  env["real_cell"] = json::parse(real_cell_config_json(config));
  env["expert"] = json::parse(expert_json);
  return env.dump();
}

bool is_real_cell_env(const std::string& env_json) {
  const json env = json::parse(env_json, nullptr, false);
  return env.is_object() && env.contains("kind") && env["kind"] == "real_cell";
}

}  // namespace ipress::real
