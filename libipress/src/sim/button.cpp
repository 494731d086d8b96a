#include "ipress/sim/button.h"

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ipress/base/error.h"

namespace ipress::sim {
namespace fs = std::filesystem;

namespace {

std::string exe_dir() {
  std::error_code ec;
  fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : exe.parent_path().string();
}

template <class T>
void get_if(const nlohmann::json& j, const char* key, T& out) {
  if (j.contains(key)) out = j.at(key).get<T>();
}

}  // namespace

std::string buttons_dir() {
  std::vector<std::string> tried;
  if (const char* env = std::getenv("IPRESS_BUTTONS_DIR"); env && *env) {
    if (fs::is_directory(env)) return env;
    tried.push_back(std::string(env) + " ($IPRESS_BUTTONS_DIR)");
  }
  const std::string ed = exe_dir();
  if (!ed.empty()) {
    const fs::path p = fs::path(ed) / ".." / "share" / "ipress" / "buttons";
    if (fs::is_directory(p)) return p.lexically_normal().string();
    tried.push_back(p.lexically_normal().string());
  }
  const fs::path src = fs::path(IPRESS_SOURCE_DIR) / "datasets" / "buttons";
  if (fs::is_directory(src)) return src.string();
  tried.push_back(src.string());
  std::string msg = "no button-type directory found; tried:";
  for (const auto& t : tried) msg += " " + t;
  throw Error(msg + " (set IPRESS_BUTTONS_DIR)");
}

std::vector<std::string> known_button_types() {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(buttons_dir()))
    if (e.is_regular_file() && e.path().extension() == ".json") names.push_back(e.path().stem().string());
  std::sort(names.begin(), names.end());
  return names;
}

ButtonType load_button_type(const std::string& name) {
  const std::string dir = buttons_dir();
  const fs::path path = fs::path(dir) / (name + ".json");
  if (name.empty() || name.find('/') != std::string::npos || !fs::is_regular_file(path)) {
    std::string known;
    for (const auto& k : known_button_types()) known += (known.empty() ? "" : ", ") + k;
    throw Error("unknown button type '" + name + "' (known in " + dir + ": " + known + ")");
  }
  std::ifstream in(path);
  if (!in) throw Error("cannot read button file " + path.string());
  std::stringstream ss;
  ss << in.rdbuf();
  ButtonType b = parse_button_type(ss.str(), name, path.string());
  b.path = path.string();
  return b;
}

ButtonType parse_button_type(const std::string& json_text, const std::string& name,
                             const std::string& source) {
  ButtonType b;
  b.name = name;
  try {
    const nlohmann::json j = nlohmann::json::parse(json_text);
    if (j.contains("mechanics")) {
      const auto& m = j.at("mechanics");
      ButtonMechanics& o = b.mechanics;
      get_if(m, "preload_n", o.preload_n);
      get_if(m, "actuation_force_n", o.actuation_force_n);
      get_if(m, "actuation_travel_m", o.actuation_travel_m);
      get_if(m, "snap_force_n", o.snap_force_n);
      get_if(m, "snap_travel_m", o.snap_travel_m);
      get_if(m, "bottom_force_n", o.bottom_force_n);
      get_if(m, "max_travel_m", o.max_travel_m);
      get_if(m, "contact_make_travel_m", o.contact_make_travel_m);
      get_if(m, "contact_break_travel_m", o.contact_break_travel_m);
      get_if(m, "release_click_travel_m", o.release_click_travel_m);
      get_if(m, "cap_mass_kg", o.cap_mass_kg);
      get_if(m, "damping_ns_per_m", o.damping_ns_per_m);
    }
    if (j.contains("geometry")) {
      const auto& g = j.at("geometry");
      ButtonGeometry& o = b.geometry;
      get_if(g, "cap_radius_m", o.cap_radius_m);
      get_if(g, "cap_height_m", o.cap_height_m);
      get_if(g, "housing_half_size_m", o.housing_half_size_m);
      get_if(g, "housing_height_m", o.housing_height_m);
      get_if(g, "cap_protrusion_m", o.cap_protrusion_m);
    }
    if (j.contains("visual")) {
      get_if(j.at("visual"), "cap_rgb", b.visual.cap_rgb);
      get_if(j.at("visual"), "housing_rgb", b.visual.housing_rgb);
    }
    if (j.contains("sound")) b.sound = audio::parse_click_sound(json_text, source);
  } catch (const nlohmann::json::exception& e) {
    throw Error("button file " + source + ": " + e.what());
  }
  validate_button_mechanics(b.mechanics, source);
  const ButtonGeometry& g = b.geometry;
  if (!(g.cap_radius_m > 0 && g.cap_height_m > 0 && g.housing_half_size_m > g.cap_radius_m &&
        g.housing_height_m > 0 && g.cap_protrusion_m > b.mechanics.max_travel_m))
    throw Error("button file " + source +
                ": geometry needs positive sizes, housing wider than the cap and a cap protrusion "
                "larger than max_travel_m");
  if (b.visual.cap_rgb.size() != 3 || b.visual.housing_rgb.size() != 3)
    throw Error("button file " + source + ": visual colours must be [r, g, b]");
  return b;
}

void validate_button_mechanics(const ButtonMechanics& m, const std::string& source) {
  const bool ok = m.preload_n >= 0 && m.actuation_force_n > m.preload_n &&
                  m.snap_force_n < m.actuation_force_n && m.snap_force_n > 0 &&
                  m.bottom_force_n > m.snap_force_n && 0 < m.actuation_travel_m &&
                  m.actuation_travel_m < m.snap_travel_m && m.snap_travel_m < m.max_travel_m &&
                  m.contact_break_travel_m < m.contact_make_travel_m &&
                  m.contact_make_travel_m < m.max_travel_m && m.contact_break_travel_m > 0 &&
                  m.release_click_travel_m > 0 && m.release_click_travel_m < m.actuation_travel_m &&
                  m.cap_mass_kg > 0 && m.damping_ns_per_m >= 0;
  if (!ok)
    throw Error("button mechanics of " + source +
                " are inconsistent: need preload < actuation force > snap force < bottom force, "
                "0 < actuation travel < snap travel < max travel, 0 < break < make < max travel, "
                "0 < release-click travel < actuation travel, cap mass > 0, damping >= 0");
}

double button_force_n(const ButtonMechanics& m, double travel_m) {
  const double x = std::clamp(travel_m, 0.0, m.max_travel_m);
  const double xs[4] = {0.0, m.actuation_travel_m, m.snap_travel_m, m.max_travel_m};
  const double fs[4] = {m.preload_n, m.actuation_force_n, m.snap_force_n, m.bottom_force_n};
  int i = 0;
  while (i < 2 && x > xs[i + 1]) ++i;
  const double u = (x - xs[i]) / (xs[i + 1] - xs[i]);
  const double s = u * u * (3.0 - 2.0 * u);
  return fs[i] + (fs[i + 1] - fs[i]) * s;
}

}  // namespace ipress::sim
