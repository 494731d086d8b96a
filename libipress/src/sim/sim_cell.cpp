#include "ipress/sim/sim_cell.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "cell_mjcf.h"
#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "mujoco_support.h"

namespace ipress::sim {

using detail::OffscreenRenderer;

namespace {

constexpr double kGravity = 9.81;
constexpr double kSettleS = 0.3;         // physics run at the start pose before step 0
constexpr int kContactRearmSteps = 5;    // steps without contact before a new ContactOnset

int require_id(const mjModel* m, mjtObj type, const char* name) {
  const int id = mj_name2id(m, type, name);
  if (id < 0) throw Error(std::string("cell model has no element named ") + name);
  return id;
}

}  // namespace

struct SimCell::Impl {
  CellConfig cfg;
  ButtonType button;
  ButtonMechanics mech;  // this episode's (jittered) mechanics
  int steps_per_tick = 100;

  mjModel* m = nullptr;
  mjData* d = nullptr;
  std::string xml;
  std::unique_ptr<OffscreenRenderer> renderer;
  std::unique_ptr<audio::Microphone> mic;

  // model addresses
  int cap_q = 0, cap_v = 0, finger_q = 0, finger_v = 0, robot_q[3] = {0, 0, 0}, robot_v[3] = {0, 0, 0};
  int finger_geom = 0, cap_geom = 0, housing_geom = 0, panel_geom = 0, force_adr = 0, torque_adr = 0;
  int camera = 0;
  double gravity_comp_n = 0;

  // episode state
  Generator noise{0};
  double tare[6] = {0, 0, 0, 0, 0, 0};
  double bias[6] = {0, 0, 0, 0, 0, 0};
  std::array<double, 3> command{};  // commanded TCP target at the end of the current tick
  std::array<double, 3> hold{};     // position held after a protective stop
  bool stopped = false;
  int tick = 0;
  int64_t physics_steps = 0;  // since step 0
  ButtonSwitch sw{ButtonMechanics{}};
  bool mcu_sample = false;
  int64_t last_closed_step = std::numeric_limits<int64_t>::min() / 2;  // physics step of the last closed sample
  bool snapped = false, bottomed = false;
  int no_contact_steps = kContactRearmSteps;
  double prev_travel = 0, prev_cap_vel_in = 0, prev_tip_vz = 0;
  std::vector<PhysicsSample> trace;
  std::vector<audio::AcousticState> acoustic;
  std::vector<audio::AcousticEvent> events;

  ~Impl() { free_model(); }
  void free_model() {
    if (d) mj_deleteData(d);
    if (m) mj_deleteModel(m);
    d = nullptr;
    m = nullptr;
  }

  double travel() const { return -d->qpos[cap_q]; }

  // Sensor reading in the convention of the record: the force/torque the tool applies to the sensor
  // in the sensor frame (z up), so pressing down on something gives Fz > 0. MuJoCo's force/torque
  // sensors report what the wrist applies to the fingertip subtree, hence the sign flip.
  void read_raw(double out[6]) const {
    for (int i = 0; i < 3; ++i) {
      out[i] = -d->sensordata[force_adr + i];
      out[3 + i] = -d->sensordata[torque_adr + i];
    }
  }

  void apply_forces() {
    d->qfrc_applied[cap_v] = button_force_n(mech, travel());
    d->qfrc_applied[robot_v[2]] = gravity_comp_n;
  }

  // MuJoCo resets the state silently when accelerations blow up; an episode must not go on after that.
  void check_stable() const {
    if (d->warning[mjWARN_BADQACC].number > 0 || d->warning[mjWARN_BADQPOS].number > 0 ||
        d->warning[mjWARN_BADQVEL].number > 0)
      throw Error("SimCell: the physics diverged (non-finite state) at t = " + std::to_string(d->time) +
                  " s; check the cell parameters (stiffness, masses, timestep)");
  }

  void set_target(const std::array<double, 3>& p) {
    for (int i = 0; i < 3; ++i) d->ctrl[i] = p[i];
  }

  std::array<double, 3> tcp() const {
    return {d->qpos[robot_q[0]], d->qpos[robot_q[1]], d->qpos[robot_q[2]]};
  }

  void load(const std::string& text) {
    free_model();
    xml = text;
    m = detail::load_model_from_xml(xml);
    d = mj_makeData(m);
    const int cap_j = require_id(m, mjOBJ_JOINT, detail::kCapJoint);
    const int finger_j = require_id(m, mjOBJ_JOINT, detail::kFingerJoint);
    cap_q = m->jnt_qposadr[cap_j];
    cap_v = m->jnt_dofadr[cap_j];
    finger_q = m->jnt_qposadr[finger_j];
    finger_v = m->jnt_dofadr[finger_j];
    for (int i = 0; i < 3; ++i) {
      const int j = require_id(m, mjOBJ_JOINT, detail::kRobotJoints[i]);
      robot_q[i] = m->jnt_qposadr[j];
      robot_v[i] = m->jnt_dofadr[j];
    }
    finger_geom = require_id(m, mjOBJ_GEOM, detail::kFingerGeom);
    cap_geom = require_id(m, mjOBJ_GEOM, detail::kCapGeom);
    housing_geom = require_id(m, mjOBJ_GEOM, detail::kHousingGeom);
    panel_geom = require_id(m, mjOBJ_GEOM, detail::kPanelGeom);
    force_adr = m->sensor_adr[require_id(m, mjOBJ_SENSOR, detail::kForceSensor)];
    torque_adr = m->sensor_adr[require_id(m, mjOBJ_SENSOR, detail::kTorqueSensor)];
    camera = require_id(m, mjOBJ_CAMERA, detail::kCamera);
    const int wrist = require_id(m, mjOBJ_BODY, "wrist");
    gravity_comp_n = m->body_subtreemass[wrist] * kGravity;
  }

  // Contacts of the fingertip: total normal force and whether any exists.
  double fingertip_contact_force(bool& any) const {
    any = false;
    double total = 0;
    for (int i = 0; i < d->ncon; ++i) {
      const mjContact& c = d->contact[i];
      if (c.geom1 != finger_geom && c.geom2 != finger_geom) continue;
      any = true;
      mjtNum f[6];
      mj_contactForce(m, d, i, f);
      total += std::max<mjtNum>(0, f[0]);
    }
    return total;
  }

  void physics_step(const std::array<double, 3>& target, double& peak_fz, cell::Observation& obs) {
    set_target(stopped ? hold : target);
    apply_forces();
    mj_step(m, d);
    check_stable();
    ++physics_steps;
    const double dt = cfg.timestep_s;
    const double t = physics_steps * dt;
    double raw[6];
    read_raw(raw);
    double w[6];
    for (int i = 0; i < 6; ++i) w[i] = raw[i] - tare[i];
    const double fnorm = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    peak_fz = std::max(peak_fz, w[2]);
    std::array<float, 6> sample;
    for (int i = 0; i < 6; ++i) {
      const double noise_sd = i < 3 ? cfg.ft_force_noise_n : cfg.ft_torque_noise_nm;
      sample[i] = static_cast<float>(w[i] + bias[i] + noise_sd * noise.normal());
    }
    obs.wrench.push_back(sample);

    const double x = travel();
    const double cap_vel_in = -d->qvel[cap_v];
    const double tip_vz = d->qvel[robot_v[2]] + d->qvel[finger_v];
    bool touching = false;
    const double contact_force = fingertip_contact_force(touching);

    // acoustic events from the physics
    if (touching && no_contact_steps >= kContactRearmSteps)
      events.push_back({audio::AcousticEventKind::ContactOnset, t - dt, std::max(0.0, -prev_tip_vz)});
    no_contact_steps = touching ? 0 : no_contact_steps + 1;
    auto crossing_time = [&](double level) {
      const double span = x - prev_travel;
      const double u = std::abs(span) > 1e-12 ? std::clamp((level - prev_travel) / span, 0.0, 1.0) : 1.0;
      return t - dt + u * dt;
    };
    if (!snapped && x >= mech.actuation_travel_m) {
      snapped = true;
      events.push_back({audio::AcousticEventKind::Snap, crossing_time(mech.actuation_travel_m), 1.0});
    } else if (snapped && x < mech.release_click_travel_m) {
      snapped = false;
      events.push_back({audio::AcousticEventKind::Release, crossing_time(mech.release_click_travel_m), 1.0});
    }
    if (!bottomed && x >= mech.max_travel_m - 5e-5) {
      bottomed = true;
      events.push_back({audio::AcousticEventKind::BottomOut, t, std::max(0.0, prev_cap_vel_in)});
    } else if (bottomed && x < mech.max_travel_m - 3e-4) {
      bottomed = false;
    }

    audio::AcousticState a;
    a.time_s = t;
    for (int i = 0; i < 3; ++i) a.eef_velocity_mps[i] = d->qvel[robot_v[i]];
    a.contact_force_n = contact_force;
    a.sliding_speed_mps = touching ? std::hypot(d->qvel[robot_v[0]], d->qvel[robot_v[1]]) : 0.0;
    a.cap_travel_m = x;
    acoustic.push_back(a);

    // the microcontroller samples the switch every physics step (1 kHz)
    mcu_sample = sw.update(x);
    if (mcu_sample) last_closed_step = physics_steps;

    if (!stopped && fnorm > cfg.protective_stop_force_n) {
      stopped = true;
      hold = tcp();
    }

    PhysicsSample p;
    p.time_s = t;
    p.cap_travel_m = x;
    p.cap_velocity_mps = cap_vel_in;
    p.press_force_n = w[2];
    p.force_norm_n = fnorm;
    p.contact_force_n = contact_force;
    p.switch_closed = mcu_sample;
    p.tcp_pos = tcp();
    p.target_pos = stopped ? hold : target;
    trace.push_back(p);

    prev_travel = x;
    prev_cap_vel_in = cap_vel_in;
    prev_tip_vz = tip_vz;
  }

  void observe(cell::Observation& obs) {
    obs.step = tick;
    obs.time_s = tick / cfg.control_rate_hz;
    obs.image_height = cfg.image_height;
    obs.image_width = cfg.image_width;
    if (renderer) {
      renderer->render(m, d, camera, obs.rgb);
    } else {
      obs.rgb.assign(static_cast<size_t>(cfg.image_height) * cfg.image_width * 3, 0);
    }
    obs.button_contact = mcu_sample ? 1 : 0;
    const double since_closed_s = static_cast<double>(physics_steps - last_closed_step) * cfg.timestep_s;
    obs.button_state = (mcu_sample || since_closed_s < cfg.button_report_hold_s) ? 1 : 0;
    obs.eef_pos = tcp();
    obs.protective_stop = stopped;
  }
};

SimCell::SimCell(const CellConfig& config) : impl_(std::make_unique<Impl>()) {
  validate_cell_config(config);
  impl_->cfg = config;
  impl_->button = load_button_type(config.button_type);
  impl_->steps_per_tick =
      static_cast<int>(std::lround(1.0 / (config.control_rate_hz * config.timestep_s)));
  detail::install_mujoco_handlers();
}

SimCell::~SimCell() = default;

cell::Observation SimCell::reset(uint64_t seed, const std::array<double, 3>& start_pos) {
  Impl& s = *impl_;
  const auto top = button_top_pos();
  for (double v : start_pos)
    if (!std::isfinite(v)) throw Error("SimCell::reset: start position is not finite");
  if (start_pos[2] < top[2] + 0.001)
    throw Error("SimCell::reset: start height " + std::to_string(start_pos[2]) +
                " m is not above the button top (" + std::to_string(top[2]) + " m)");

  Generator look_gen = Generator::derive(seed, 101);
  const detail::SceneLook look = s.cfg.randomize_visuals ? detail::random_look(s.button, look_gen)
                                                          : detail::default_look(s.button);
  s.load(detail::cell_mjcf(s.cfg, s.button, look));
  s.mech = s.button.mechanics;
  Generator mech_gen = Generator::derive(seed, 104);
  const double scale = std::clamp(1.0 + s.cfg.button_force_jitter * mech_gen.normal(), 0.8, 1.2);
  s.mech.preload_n *= scale;
  s.mech.actuation_force_n *= scale;
  s.mech.snap_force_n *= scale;
  s.mech.bottom_force_n *= scale;

  for (int i = 0; i < 3; ++i) s.d->qpos[s.robot_q[i]] = start_pos[i];
  s.set_target(start_pos);
  mj_forward(s.m, s.d);
  const int settle = static_cast<int>(std::lround(kSettleS / s.cfg.timestep_s));
  for (int k = 0; k < settle; ++k) {
    s.set_target(start_pos);
    s.apply_forces();
    mj_step(s.m, s.d);
    s.check_stable();
  }
  s.read_raw(s.tare);  // the sensor is zeroed at rest, as on the real cell

  s.noise = Generator::derive(seed, 102);
  for (int i = 0; i < 6; ++i) s.bias[i] = (i < 3 ? s.cfg.ft_force_bias_n : s.cfg.ft_torque_bias_nm) * s.noise.normal();
  s.command = start_pos;
  s.stopped = false;
  s.tick = 0;
  s.physics_steps = 0;
  s.sw = ButtonSwitch(s.mech);
  s.mcu_sample = s.sw.update(s.travel());
  s.last_closed_step = s.mcu_sample ? 0 : std::numeric_limits<int64_t>::min() / 2;
  s.snapped = false;
  s.bottomed = false;
  s.no_contact_steps = kContactRearmSteps;
  s.prev_travel = s.travel();
  s.prev_cap_vel_in = 0;
  s.prev_tip_vz = 0;
  s.trace.clear();
  s.events.clear();
  s.acoustic.clear();

  cell::Observation obs;
  const int64_t preroll = std::llround(s.cfg.mic_preroll_s * s.cfg.mic.sample_rate_hz);
  if (s.cfg.synthesize_audio) {
    s.mic = std::make_unique<audio::Microphone>(s.cfg.mic, s.button.sound, Generator::derive(seed, 103).next_u64());
    s.mic->synthesize_idle(s.cfg.mic_preroll_s, obs.mic);
  } else {
    s.mic.reset();
    obs.mic.assign(static_cast<size_t>(preroll), 0.0f);
  }

  if (s.cfg.render) {
    if (!s.renderer) s.renderer = std::make_unique<OffscreenRenderer>(s.cfg.image_height, s.cfg.image_width);
    s.renderer->set_model(s.m);
  }
  s.observe(obs);
  return obs;
}

cell::Observation SimCell::step(const std::array<double, 3>& action_m) {
  Impl& s = *impl_;
  if (!s.m) throw Error("SimCell::step called before reset");
  std::array<double, 3> a = action_m;
  for (double v : a)
    if (!std::isfinite(v)) throw Error("SimCell::step: action is not finite");
  const double n = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
  if (n > s.cfg.max_step_m)
    for (double& v : a) v *= s.cfg.max_step_m / n;

  // The EEF frame has the cell frame's orientation, so the displacement adds directly.
  const std::array<double, 3> p0 = s.command;
  const std::array<double, 3> p1 = {p0[0] + a[0], p0[1] + a[1], p0[2] + a[2]};
  if (!s.stopped) s.command = p1;

  cell::Observation obs;
  obs.wrench.reserve(s.steps_per_tick);
  s.trace.clear();
  s.acoustic.clear();
  s.events.clear();
  double peak_fz = -1e300;
  const int n_steps = s.steps_per_tick;
  for (int k = 1; k <= n_steps; ++k) {
    const double u = static_cast<double>(k) / n_steps;
    const std::array<double, 3> target = {p0[0] + (p1[0] - p0[0]) * u, p0[1] + (p1[1] - p0[1]) * u,
                                          p0[2] + (p1[2] - p0[2]) * u};
    s.physics_step(target, peak_fz, obs);
  }
  ++s.tick;
  if (s.stopped) s.command = s.hold;
  const double t_end = s.tick / s.cfg.control_rate_hz;
  if (s.mic) {
    s.mic->synthesize(s.acoustic, s.events, t_end, obs.mic);
  } else {
    const int64_t want = std::llround(t_end * s.cfg.mic.sample_rate_hz) -
                         std::llround((s.tick - 1) / s.cfg.control_rate_hz * s.cfg.mic.sample_rate_hz);
    obs.mic.assign(static_cast<size_t>(want), 0.0f);
  }
  obs.peak_fz_n = peak_fz;
  s.observe(obs);
  return obs;
}

double SimCell::control_rate_hz() const { return impl_->cfg.control_rate_hz; }
double SimCell::mic_rate_hz() const { return impl_->cfg.mic.sample_rate_hz; }
double SimCell::ft_rate_hz() const { return 1.0 / impl_->cfg.timestep_s; }
std::array<double, 3> SimCell::button_top_pos() const {
  return {impl_->cfg.button_xy_m[0], impl_->cfg.button_xy_m[1], impl_->button.geometry.cap_top_m()};
}
const CellConfig& SimCell::config() const { return impl_->cfg; }
const ButtonType& SimCell::button() const { return impl_->button; }
const ButtonMechanics& SimCell::episode_mechanics() const { return impl_->mech; }
const std::vector<PhysicsSample>& SimCell::last_trace() const { return impl_->trace; }
const std::vector<audio::AcousticEvent>& SimCell::last_events() const { return impl_->events; }
const std::string& SimCell::model_xml() const { return impl_->xml; }
void SimCell::render(std::vector<uint8_t>& rgb) {
  if (!impl_->m) throw Error("SimCell::render called before reset");
  if (impl_->renderer)
    impl_->renderer->render(impl_->m, impl_->d, impl_->camera, rgb);
  else
    rgb.assign(static_cast<size_t>(impl_->cfg.image_height) * impl_->cfg.image_width * 3, 0);
}

}  // namespace ipress::sim
