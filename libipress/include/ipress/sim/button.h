#pragma once
// Push-button types of the simulated cell: the mechanics (snap-action force-travel curve, electrical
// contact with hysteresis), geometry and look of one button, read from datasets/buttons/<name>.json
// ("mechanics", "geometry", "visual" objects; the "sound" object belongs to audio/microphone.h).
// Travel is in metres, 0 = cap at rest, positive = pressed in; forces in newtons.
#include <string>
#include <vector>

#include "ipress/audio/microphone.h"

namespace ipress::sim {

/// Force-travel curve knots (a smoothstep between consecutive knots, so the force is C1 and monotone
/// between knots): (0, preload) -> (actuation, peak) -> (snap, drop) -> (max_travel, bottom). The hard
/// stop at max_travel is a joint limit in the physics, not part of the curve.
struct ButtonMechanics {
  double preload_n = 0.5;
  double actuation_force_n = 3.0;
  double actuation_travel_m = 0.0015;
  double snap_force_n = 1.2;
  double snap_travel_m = 0.002;
  double bottom_force_n = 2.6;
  double max_travel_m = 0.003;
  double contact_make_travel_m = 0.0019;   // contact closes at travel >= make
  double contact_break_travel_m = 0.0013;  // and opens again at travel < break (< make)
  double release_click_travel_m = 0.0012;  // the dome snaps back (release click) below this travel
  double cap_mass_kg = 0.004;
  double damping_ns_per_m = 0.6;           // slide-joint damping of the cap
};

struct ButtonGeometry {
  double cap_radius_m = 0.006;
  double cap_height_m = 0.005;
  double housing_half_size_m = 0.009;  // square housing, half side
  double housing_height_m = 0.004;     // above the panel surface
  double cap_protrusion_m = 0.004;     // cap top above the housing top at rest
  /// Height of the cap top above the panel surface at rest.
  double cap_top_m() const { return housing_height_m + cap_protrusion_m; }
};

struct ButtonVisual {
  std::vector<double> cap_rgb = {0.86, 0.10, 0.08};
  std::vector<double> housing_rgb = {0.08, 0.08, 0.09};
};

struct ButtonType {
  std::string name;
  std::string path;  // file it was read from ("" if parsed from text)
  ButtonMechanics mechanics;
  ButtonGeometry geometry;
  ButtonVisual visual;
  audio::ClickSound sound;  // default ClickSound if the file has no "sound" object
};

/// Directory of the button files: $IPRESS_BUTTONS_DIR, else <exe dir>/../share/ipress/buttons, else
/// <source dir>/datasets/buttons (the first that exists). Throws ipress::Error if none exists.
std::string buttons_dir();
/// Names (file stems) of the *.json files in buttons_dir(), sorted.
std::vector<std::string> known_button_types();
/// Loads <buttons_dir()>/<name>.json. Unknown name -> ipress::Error listing the known types.
ButtonType load_button_type(const std::string& name);
/// Parses a button file's text; missing keys keep their defaults. Throws ipress::Error naming source
/// on bad JSON or inconsistent mechanics (knots not increasing in travel, make <= break, ...).
ButtonType parse_button_type(const std::string& json_text, const std::string& name,
                             const std::string& source = "<json>");
/// Throws ipress::Error (naming source) unless the mechanics are physically consistent.
void validate_button_mechanics(const ButtonMechanics& m, const std::string& source);

/// The spring force [N] the cap exerts outward at a given travel (clamped to [0, max_travel]).
double button_force_n(const ButtonMechanics& m, double travel_m);

/// Electrical contact with hysteresis: closes at travel >= make, opens at travel < break.
class ButtonSwitch {
 public:
  explicit ButtonSwitch(const ButtonMechanics& m) : make_m_(m.contact_make_travel_m),
                                                    break_m_(m.contact_break_travel_m) {}
  /// Updates the state from the current travel and returns it.
  bool update(double travel_m) {
    if (!closed_ && travel_m >= make_m_) closed_ = true;
    else if (closed_ && travel_m < break_m_) closed_ = false;
    return closed_;
  }
  bool closed() const { return closed_; }
  void reset() { closed_ = false; }

 private:
  double make_m_, break_m_;
  bool closed_ = false;
};

}  // namespace ipress::sim
