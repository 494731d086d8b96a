#pragma once
// Private: the MJCF text of the cell model for one episode (sim_cell.cpp loads it).
#include <array>
#include <string>

#include "ipress/base/rng.h"
#include "ipress/sim/button.h"
#include "ipress/sim/cell_config.h"

namespace ipress::sim::detail {

/// The per-episode look of the scene.
struct SceneLook {
  std::array<double, 3> light_dir = {0.25, 0.35, -1.0};
  double light_diffuse = 0.65;
  double headlight_diffuse = 0.35;
  double ambient = 0.25;
  std::string panel_builtin = "checker";  // checker | gradient | speckle (flat + random marks)
  std::array<double, 3> panel_rgb1 = {0.62, 0.63, 0.65};
  std::array<double, 3> panel_rgb2 = {0.55, 0.56, 0.58};
  double panel_texrepeat = 12;
  std::array<double, 3> cap_rgb = {0.86, 0.10, 0.08};
  std::array<double, 3> housing_rgb = {0.08, 0.08, 0.09};
  std::array<double, 3> finger_rgb = {0.30, 0.31, 0.34};
};

/// The defaults of the cell with the button's own colours (randomisation off).
SceneLook default_look(const ButtonType& button);
/// A randomised look: light direction/intensity, panel colours and texture, colour jitter of the
/// cap and housing (the cap keeps its hue family, so the button stays recognisable).
SceneLook random_look(const ButtonType& button, Generator& g);

/// Names of the model elements sim_cell.cpp looks up.
inline constexpr const char* kCapJoint = "cap_slide";
inline constexpr const char* kFingerJoint = "fingertip_slide";
inline constexpr const char* kRobotJoints[3] = {"robot_x", "robot_y", "robot_z"};
inline constexpr const char* kFingerGeom = "finger";
inline constexpr const char* kCapGeom = "cap";
inline constexpr const char* kHousingGeom = "housing";
inline constexpr const char* kPanelGeom = "panel";
inline constexpr const char* kForceSensor = "ft_force";
inline constexpr const char* kTorqueSensor = "ft_torque";
inline constexpr const char* kCamera = "wrist_cam";

std::string cell_mjcf(const CellConfig& config, const ButtonType& button, const SceneLook& look);

}  // namespace ipress::sim::detail
