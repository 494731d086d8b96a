#include "cell_mjcf.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace ipress::sim::detail {
namespace {

std::string v3(const std::array<double, 3>& v) {
  std::ostringstream s;
  s.precision(9);
  s << v[0] << ' ' << v[1] << ' ' << v[2];
  return s.str();
}

std::array<double, 3> to3(const std::vector<double>& v) { return {v[0], v[1], v[2]}; }

std::array<double, 3> jitter_rgb(const std::array<double, 3>& c, Generator& g, double scale) {
  const double gain = g.uniform(1.0 - scale, 1.0 + scale);
  std::array<double, 3> o;
  for (int i = 0; i < 3; ++i) o[i] = std::clamp(c[i] * gain + g.uniform(-0.04, 0.04), 0.0, 1.0);
  return o;
}

}  // namespace

SceneLook default_look(const ButtonType& button) {
  SceneLook look;
  look.cap_rgb = to3(button.visual.cap_rgb);
  look.housing_rgb = to3(button.visual.housing_rgb);
  return look;
}

SceneLook random_look(const ButtonType& button, Generator& g) {
  SceneLook look = default_look(button);
  const double az = g.uniform(0.0, 2.0 * M_PI);
  const double tilt = g.uniform(0.2, 0.7);  // 11 to 40 degrees off vertical
  look.light_dir = {std::sin(tilt) * std::cos(az), std::sin(tilt) * std::sin(az), -std::cos(tilt)};
  look.light_diffuse = g.uniform(0.45, 0.85);
  look.headlight_diffuse = g.uniform(0.2, 0.45);
  look.ambient = g.uniform(0.15, 0.35);
  static const char* kBuiltins[3] = {"checker", "gradient", "speckle"};
  look.panel_builtin = kBuiltins[g.uniform_int(3)];
  // panel: light-to-mid greys with a slight random tint, two nearby shades
  const double base = g.uniform(0.35, 0.8);
  for (int i = 0; i < 3; ++i) look.panel_rgb1[i] = std::clamp(base + g.uniform(-0.08, 0.08), 0.0, 1.0);
  const double delta = g.uniform(0.04, 0.15) * (g.bernoulli(0.5) ? 1 : -1);
  for (int i = 0; i < 3; ++i) look.panel_rgb2[i] = std::clamp(look.panel_rgb1[i] + delta, 0.0, 1.0);
  look.panel_texrepeat = look.panel_builtin == "gradient" ? g.uniform(1.0, 3.0) : g.uniform(4.0, 20.0);
  look.cap_rgb = jitter_rgb(look.cap_rgb, g, 0.15);
  look.housing_rgb = jitter_rgb(look.housing_rgb, g, 0.3);
  look.finger_rgb = jitter_rgb(look.finger_rgb, g, 0.2);
  return look;
}

std::string cell_mjcf(const CellConfig& c, const ButtonType& b, const SceneLook& look) {
  const ButtonGeometry& geo = b.geometry;
  const ButtonMechanics& mech = b.mechanics;
  const double bx = c.button_xy_m[0], by = c.button_xy_m[1];
  const double r = c.fingertip_radius_m, len = c.fingertip_length_m;

  // camera frame: looks along its -z axis at the target; x = cell x (image right)
  std::array<double, 3> d = {c.camera_target_m[0] - c.camera_pos_m[0],
                             c.camera_target_m[1] - c.camera_pos_m[1],
                             c.camera_target_m[2] - c.camera_pos_m[2]};
  const double dn = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  const std::array<double, 3> z = {-d[0] / dn, -d[1] / dn, -d[2] / dn};
  std::array<double, 3> x = {1, 0, 0};
  const double xz = x[0] * z[0];
  x = {x[0] - xz * z[0], -xz * z[1], -xz * z[2]};
  const double xn = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
  x = {x[0] / xn, x[1] / xn, x[2] / xn};
  const std::array<double, 3> y = {z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2],
                                   z[0] * x[1] - z[1] * x[0]};

  std::ostringstream s;
  s.precision(9);
  s << "<mujoco model=\"ipress_cell\">\n"
    << "  <compiler angle=\"radian\" autolimits=\"true\"/>\n"
    << "  <option timestep=\"" << c.timestep_s << "\" integrator=\"Euler\" gravity=\"0 0 -9.81\"/>\n"
    << "  <size njmax=\"300\" nconmax=\"60\"/>\n"
    << "  <statistic extent=\"0.3\" center=\"0 0 0\"/>\n"
    << "  <visual>\n"
    << "    <global offwidth=\"" << c.image_width << "\" offheight=\"" << c.image_height << "\"/>\n"
    << "    <quality shadowsize=\"1024\" offsamples=\"" << c.render_msaa_samples << "\"/>\n"
    << "    <map znear=\"0.013\" zfar=\"10\"/>\n"
    << "    <headlight ambient=\"" << look.ambient << ' ' << look.ambient << ' ' << look.ambient
    << "\" diffuse=\"" << look.headlight_diffuse << ' ' << look.headlight_diffuse << ' '
    << look.headlight_diffuse << "\" specular=\"0.05 0.05 0.05\"/>\n"
    << "  </visual>\n"
    << "  <asset>\n"
    << "    <texture name=\"panel_tex\" type=\"2d\" builtin=\""
    << (look.panel_builtin == "speckle" ? "flat" : look.panel_builtin) << "\" rgb1=\""
    << v3(look.panel_rgb1) << "\" rgb2=\"" << v3(look.panel_rgb2) << "\" width=\"128\" height=\"128\""
    << (look.panel_builtin == "speckle" ? " mark=\"random\" random=\"0.08\" markrgb=\"" + v3(look.panel_rgb2) + "\""
                                        : std::string())
    << "/>\n"
    << "    <material name=\"panel_mat\" texture=\"panel_tex\" texrepeat=\"" << look.panel_texrepeat
    << ' ' << look.panel_texrepeat << "\" specular=\"0.15\" shininess=\"0.2\"/>\n"
    << "  </asset>\n"
    << "  <worldbody>\n"
    << "    <light name=\"key\" directional=\"true\" castshadow=\"" << (c.render_shadows ? "true" : "false") << "\" pos=\"0 0 1\" dir=\""
    << v3(look.light_dir) << "\" diffuse=\"" << look.light_diffuse << ' ' << look.light_diffuse
    << ' ' << look.light_diffuse << "\" specular=\"0.2 0.2 0.2\"/>\n"
    // panel: contype 1 / conaffinity 0 so static geoms never collide with each other or the cap;
    // the fingertip (contype 2, conaffinity 1) collides with all of them.
    << "    <geom name=\"panel\" type=\"box\" pos=\"" << bx << ' ' << by
    << " -0.01\" size=\"0.25 0.25 0.01\" material=\"panel_mat\" contype=\"1\" conaffinity=\"0\"/>\n"
    << "    <geom name=\"housing\" type=\"box\" pos=\"" << bx << ' ' << by << ' '
    << geo.housing_height_m / 2 << "\" size=\"" << geo.housing_half_size_m << ' '
    << geo.housing_half_size_m << ' ' << geo.housing_height_m / 2 << "\" rgba=\""
    << v3(look.housing_rgb) << " 1\" contype=\"1\" conaffinity=\"0\"/>\n"
    << "    <body name=\"cap_body\" pos=\"" << bx << ' ' << by << ' '
    << geo.cap_top_m() - geo.cap_height_m / 2 << "\">\n"
    << "      <joint name=\"cap_slide\" type=\"slide\" axis=\"0 0 1\" range=\"" << -mech.max_travel_m
    << " 0\" damping=\"" << mech.damping_ns_per_m
    << "\" solreflimit=\"0.002 1\" solimplimit=\"0.99 0.999 0.0001\"/>\n"
    << "      <geom name=\"cap\" type=\"cylinder\" size=\"" << geo.cap_radius_m << ' '
    << geo.cap_height_m / 2 << "\" mass=\"" << mech.cap_mass_kg << "\" rgba=\"" << v3(look.cap_rgb)
    << " 1\" contype=\"1\" conaffinity=\"0\"/>\n"
    << "    </body>\n"
    // robot: the wrist body's origin is the TCP; its three slide joints are the Cartesian axes
    << "    <body name=\"wrist\" pos=\"0 0 0\">\n"
    << "      <joint name=\"robot_x\" type=\"slide\" axis=\"1 0 0\" damping=\"" << c.robot_damping_ns_per_m
    << "\"/>\n"
    << "      <joint name=\"robot_y\" type=\"slide\" axis=\"0 1 0\" damping=\"" << c.robot_damping_ns_per_m
    << "\"/>\n"
    << "      <joint name=\"robot_z\" type=\"slide\" axis=\"0 0 1\" damping=\"" << c.robot_damping_ns_per_m
    << "\"/>\n"
    << "      <geom name=\"ft_housing\" type=\"cylinder\" pos=\"0 0 " << len + 0.008
    << "\" size=\"0.022 0.008\" mass=\"0.01\" rgba=\"0.72 0.73 0.75 1\" contype=\"0\" conaffinity=\"0\"/>\n"
    << "      <geom name=\"flange\" type=\"cylinder\" pos=\"0 0 " << len + 0.03 << "\" size=\"0.032 0.014\" mass=\""
    << c.robot_mass_kg << "\" rgba=\"0.35 0.37 0.4 1\" contype=\"0\" conaffinity=\"0\"/>\n"
    << "      <geom name=\"camera_housing\" type=\"box\" pos=\"" << c.camera_pos_m[0] << ' '
    << c.camera_pos_m[1] - 0.012 << ' ' << c.camera_pos_m[2] + 0.004
    << "\" size=\"0.021 0.01 0.012\" mass=\"0.01\" rgba=\"0.1 0.1 0.1 1\" contype=\"0\" conaffinity=\"0\"/>\n"
    << "      <camera name=\"wrist_cam\" pos=\"" << v3(c.camera_pos_m) << "\" xyaxes=\"" << v3(x) << ' '
    << v3(y) << "\" fovy=\"" << c.camera_fovy_deg << "\"/>\n"
    << "      <body name=\"fingertip\" pos=\"0 0 0\">\n"
    << "        <joint name=\"fingertip_slide\" type=\"slide\" axis=\"0 0 1\" range=\"-0.002 "
    << c.fingertip_max_compression_m << "\" stiffness=\"" << c.fingertip_stiffness_n_per_m
    << "\" damping=\"" << c.fingertip_damping_ns_per_m << "\" solreflimit=\"0.002 1\"/>\n"
    << "        <site name=\"ft_site\" pos=\"0 0 " << len << "\" size=\"0.004\"/>\n"
    << "        <geom name=\"finger\" type=\"capsule\" fromto=\"0 0 " << r << " 0 0 " << len - r
    << "\" size=\"" << r << "\" mass=\"" << c.fingertip_mass_kg << "\" rgba=\"" << v3(look.finger_rgb)
    << " 1\" contype=\"2\" conaffinity=\"1\" condim=\"3\" friction=\"0.9 0.005 0.0001\""
    << " solref=\"0.002 1\" solimp=\"0.95 0.99 0.0005\"/>\n"
    << "      </body>\n"
    << "    </body>\n"
    << "  </worldbody>\n"
    << "  <actuator>\n";
  for (const char* j : kRobotJoints)
    s << "    <position joint=\"" << j << "\" kp=\"" << c.robot_stiffness_n_per_m << "\"/>\n";
  s << "  </actuator>\n"
    << "  <sensor>\n"
    << "    <force name=\"ft_force\" site=\"ft_site\"/>\n"
    << "    <torque name=\"ft_torque\" site=\"ft_site\"/>\n"
    << "  </sensor>\n"
    << "</mujoco>\n";
  return s.str();
}

}  // namespace ipress::sim::detail
