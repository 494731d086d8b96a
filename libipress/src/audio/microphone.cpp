#include "ipress/audio/microphone.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"

namespace ipress::audio {
namespace {

constexpr double kTwoPi = 2.0 * M_PI;

// RBJ audio-EQ-cookbook biquad, transposed direct form II, double state.
struct Biquad {
  double b0 = 1, b1 = 0, b2 = 0, a1 = 0, a2 = 0;
  double z1 = 0, z2 = 0;

  static Biquad make(bool highpass, double cutoff_hz, double rate_hz, double q) {
    const double w0 = kTwoPi * cutoff_hz / rate_hz;
    const double cw = std::cos(w0), alpha = std::sin(w0) / (2.0 * q);
    const double a0 = 1.0 + alpha;
    Biquad f;
    if (highpass) {
      f.b0 = (1.0 + cw) / 2.0 / a0;
      f.b1 = -(1.0 + cw) / a0;
    } else {
      f.b0 = (1.0 - cw) / 2.0 / a0;
      f.b1 = (1.0 - cw) / a0;
    }
    f.b2 = f.b0;
    f.a1 = -2.0 * cw / a0;
    f.a2 = (1.0 - alpha) / a0;
    return f;
  }
  double process(double x) {
    const double y = b0 * x + z1;
    z1 = b1 * x - a1 * y + z2;
    z2 = b2 * x - a2 * y;
    return y;
  }
};

// Chamberlin state-variable filter (band-pass output). coefficient() is 2 sin(pi fc / fs), evaluated
// by its Taylor series (fc <= fs/6, error < 1e-7), cheap enough to follow a moving centre per sample.
struct Svf {
  double low = 0, band = 0;
  static double coefficient(double center_hz, double rate_hz) {
    const double x = M_PI * std::min(center_hz, rate_hz / 6.0) / rate_hz, x2 = x * x;
    return 2.0 * x * (1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0)));
  }
  double process(double x, double f, double damping) {
    low += f * band;
    const double high = x - low - damping * band;
    band += f * high;
    return band;
  }
};

// One sound object (click, tap, knock, voice-like burst). Its value at time t >= start_s is
//   env(t) * (sum_k a_k exp(-(t-start)/d_k) sin(2 pi f_k (t-start) + phi_k) + noise_amp exp(-(t-start)/nd) n)
// with n ~ N(0,1) drawn from the voice's own generator, one per rendered sample.
struct Partial {
  double freq_hz, decay_s, amplitude, phase;  // decay_s <= 0: no decay
};
struct Voice {
  double start_s = 0;  // absolute stream time (pre-roll included)
  double end_s = 0;
  double hann_s = 0;   // > 0: sin^2 envelope over this duration (voice-like bursts)
  std::vector<Partial> partials;
  double noise_amp = 0, noise_decay_s = 1e-3;
  Generator noise_rng{0};

  double sample(double t) {
    const double u = t - start_s;
    double v = 0;
    for (const Partial& p : partials) {
      const double env = p.decay_s > 0 ? std::exp(-u / p.decay_s) : 1.0;
      v += p.amplitude * env * std::sin(kTwoPi * p.freq_hz * u + p.phase);
    }
    if (noise_amp > 0) v += noise_amp * std::exp(-u / noise_decay_s) * noise_rng.normal();
    if (hann_s > 0) {
      const double s = std::sin(M_PI * std::min(u / hann_s, 1.0));
      v *= s * s;
    }
    return v;
  }
  void finish_setup() {
    double len = hann_s;
    for (const Partial& p : partials) len = std::max(len, p.decay_s > 0 ? 9.0 * p.decay_s : 0.0);
    if (noise_amp > 0) len = std::max(len, 9.0 * noise_decay_s);
    end_s = start_s + len;
  }
};

double lognormal_factor(Generator& g, double rel_sd) { return std::exp(rel_sd * g.normal()); }

void check_positive(double v, const char* name) {
  if (!(v > 0) || !std::isfinite(v))
    throw Error(std::string("Microphone: ") + name + " must be finite and > 0, got " + std::to_string(v));
}
void check_non_negative(double v, const char* name) {
  if (!(v >= 0) || !std::isfinite(v))
    throw Error(std::string("Microphone: ") + name + " must be finite and >= 0, got " + std::to_string(v));
}

}  // namespace

// ------------------------------------------------------------------------------------------------
ClickSound parse_click_sound(const std::string& json_text, const std::string& source) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(json_text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(source + ": not valid JSON: " + e.what());
  }
  if (j.is_object() && j.contains("sound")) j = j["sound"];
  if (!j.is_object() || !j.contains("modes"))
    throw Error(source + ": no \"sound\" object with \"modes\" (the button type's click sound)");
  ClickSound s;
  try {
    s.modes.clear();
    for (const auto& m : j.at("modes")) {
      ClickMode mode;
      mode.freq_hz = m.at("freq_hz").get<double>();
      mode.decay_s = m.at("decay_s").get<double>();
      mode.amplitude = m.at("amplitude").get<double>();
      if (!(mode.freq_hz > 0 && mode.freq_hz < 24000) || !(mode.decay_s > 0) || !(mode.amplitude >= 0))
        throw Error(source + ": sound.modes: invalid mode (freq_hz " + std::to_string(mode.freq_hz) +
                    ", decay_s " + std::to_string(mode.decay_s) + ", amplitude " +
                    std::to_string(mode.amplitude) + "): need 0 < freq_hz < 24000, decay_s > 0, amplitude >= 0");
      s.modes.push_back(mode);
    }
    s.freq_jitter = j.value("freq_jitter", s.freq_jitter);
    s.decay_jitter = j.value("decay_jitter", s.decay_jitter);
    s.amp_jitter = j.value("amp_jitter", s.amp_jitter);
    s.release_gain = j.value("release_gain", s.release_gain);
    s.tap_gain = j.value("tap_gain", s.tap_gain);
    s.bottom_out_gain = j.value("bottom_out_gain", s.bottom_out_gain);
    s.click_noise = j.value("click_noise", s.click_noise);
  } catch (const nlohmann::json::exception& e) {
    throw Error(source + ": bad \"sound\" object: " + e.what());
  }
  if (s.modes.empty()) throw Error(source + ": sound.modes is empty");
  for (double v : {s.freq_jitter, s.decay_jitter, s.amp_jitter, s.release_gain, s.tap_gain,
                   s.bottom_out_gain, s.click_noise})
    if (!(v >= 0) || !std::isfinite(v)) throw Error(source + ": sound: gains and jitters must be >= 0");
  return s;
}

ClickSound load_click_sound(const std::string& button_json_path) {
  std::ifstream in(button_json_path);
  if (!in) throw Error(button_json_path + ": cannot open button type file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_click_sound(ss.str(), button_json_path);
}

// ------------------------------------------------------------------------------------------------
struct Microphone::Impl {
  MicrophoneConfig cfg;
  ClickSound sound;
  uint64_t seed;
  double fs;
  double quant_scale;

  // stream position
  int64_t n = 0;            // absolute samples produced (pre-roll included)
  int64_t origin = -1;      // absolute index of episode sample 0 (set by the first synthesize)
  AcousticState state{};    // current (zero-order-held) physics state
  bool have_state = false;
  std::vector<AcousticState> pending;  // states given but not yet reached (time_s > last sample)
  size_t pending_next = 0;

  // per-episode randomisation
  double room_rms = 0, motor_pitch = 1;
  double room_lp_a = 0, room_lp_norm = 1;
  double smooth_a = 0;

  // continuous sources (each with its own generator, one draw per sample per source)
  Generator room_rng{0}, motor_rng{0}, rub_rng{0}, distractor_rng{0};
  double room_lp = 0;
  double motor_level = 0, motor_f0 = 0, motor_phase = 0;
  Svf motor_svf, rub_svf;
  double rub_level = 0, rub_coef = 0;

  // discrete sources
  std::vector<Voice> voices;  // sorted by start_s (ties keep insertion order)
  double next_distractor_s = std::numeric_limits<double>::infinity();
  uint64_t distractor_count = 0;
  std::vector<double> distractor_abs_s;

  Biquad hp, lp;

  Impl(const MicrophoneConfig& c, const ClickSound& s, uint64_t sd) : cfg(c), sound(s), seed(sd) {
    check_positive(cfg.sample_rate_hz, "sample_rate_hz");
    fs = cfg.sample_rate_hz;
    if (cfg.bits < 8 || cfg.bits > 32) throw Error("Microphone: bits must be in [8, 32], got " + std::to_string(cfg.bits));
    if (!(cfg.highpass_hz > 0 && cfg.highpass_hz < fs / 2) || !(cfg.lowpass_hz > 0 && cfg.lowpass_hz < fs / 2))
      throw Error("Microphone: highpass_hz and lowpass_hz must be in (0, sample_rate/2)");
    if (!(cfg.room_noise_db_min <= cfg.room_noise_db_max))
      throw Error("Microphone: room_noise_db_min must be <= room_noise_db_max");
    check_positive(cfg.room_lowpass_hz, "room_lowpass_hz");
    check_positive(cfg.motor_full_speed_mps, "motor_full_speed_mps");
    check_positive(cfg.motor_noise_center_hz, "motor_noise_center_hz");
    check_positive(cfg.rub_center_hz, "rub_center_hz");
    for (auto [v, name] : {std::pair{cfg.motor_base_hz, "motor_base_hz"}, {cfg.motor_hz_per_mps, "motor_hz_per_mps"},
                           {cfg.motor_pitch_jitter, "motor_pitch_jitter"}, {cfg.motor_hum_gain, "motor_hum_gain"},
                           {cfg.motor_noise_gain, "motor_noise_gain"}, {cfg.rub_gain, "rub_gain"},
                           {cfg.distractor_rate_hz, "distractor_rate_hz"}, {cfg.distractor_gain, "distractor_gain"}})
      check_non_negative(v, name);
    if (sound.modes.empty()) throw Error("Microphone: the ClickSound has no modes");
    quant_scale = std::ldexp(1.0, cfg.bits - 1);

    Generator episode = Generator::derive(seed, 0);
    const double db = episode.uniform(cfg.room_noise_db_min, cfg.room_noise_db_max);
    room_rms = std::pow(10.0, db / 20.0);
    motor_pitch = std::exp(cfg.motor_pitch_jitter * episode.normal());
    room_rng = Generator::derive(seed, 1);
    motor_rng = Generator::derive(seed, 2);
    rub_rng = Generator::derive(seed, 3);
    distractor_rng = Generator::derive(seed, 4);

    room_lp_a = 1.0 - std::exp(-kTwoPi * cfg.room_lowpass_hz / fs);
    room_lp_norm = std::sqrt((2.0 - room_lp_a) / room_lp_a);  // unit variance of the low-passed noise
    smooth_a = 1.0 - std::exp(-1.0 / (fs * 0.005));
    motor_f0 = cfg.motor_base_hz * motor_pitch;
    rub_coef = Svf::coefficient(cfg.rub_center_hz, fs);
    hp = Biquad::make(true, cfg.highpass_hz, fs, M_SQRT1_2);
    lp = Biquad::make(false, cfg.lowpass_hz, fs, M_SQRT1_2);
    if (cfg.distractor_rate_hz > 0) next_distractor_s = draw_interarrival();
  }

  double draw_interarrival() {
    double u = distractor_rng.uniform();
    while (u <= 0.0) u = distractor_rng.uniform();
    return -std::log(u) / cfg.distractor_rate_hz;
  }

  void insert_voice(Voice&& v) {
    v.finish_setup();
    auto it = std::upper_bound(voices.begin(), voices.end(), v.start_s,
                               [](double t, const Voice& o) { return t < o.start_s; });
    voices.insert(it, std::move(v));
  }

  // A modal click from the button's modes, jittered with g (per press).
  Voice make_click(double start_abs, double gain, Generator g) {
    Voice v;
    v.start_s = start_abs;
    for (const ClickMode& m : sound.modes) {
      Partial p;
      p.freq_hz = std::min(m.freq_hz * (1.0 + sound.freq_jitter * g.normal()), 0.45 * fs);
      p.freq_hz = std::max(p.freq_hz, 20.0);
      p.decay_s = m.decay_s * lognormal_factor(g, sound.decay_jitter);
      p.amplitude = gain * m.amplitude * std::max(0.0, 1.0 + sound.amp_jitter * g.normal());
      p.phase = g.uniform(0.0, kTwoPi);
      v.partials.push_back(p);
    }
    v.noise_amp = gain * sound.click_noise * sound.modes.front().amplitude;
    v.noise_decay_s = 0.0005;
    v.noise_rng = Generator(g.next_u64());
    return v;
  }

  // A short knock: low modes + noise burst; peak ~ gain.
  Voice make_knock(double start_abs, double gain, double f_lo, double f_hi, double decay_lo, double decay_hi,
                   int n_modes, Generator g) {
    Voice v;
    v.start_s = start_abs;
    for (int k = 0; k < n_modes; ++k) {
      Partial p;
      p.freq_hz = g.uniform(f_lo, f_hi);
      p.decay_s = g.uniform(decay_lo, decay_hi);
      p.amplitude = gain * g.uniform(0.4, 1.0) / n_modes;
      p.phase = g.uniform(0.0, kTwoPi);
      v.partials.push_back(p);
    }
    v.noise_amp = 0.3 * gain;
    v.noise_decay_s = 0.0008;
    v.noise_rng = Generator(g.next_u64());
    return v;
  }

  void add_event(const AcousticEvent& e) {
    if (!std::isfinite(e.time_s) || !std::isfinite(e.strength))
      throw Error("Microphone::synthesize: event with non-finite time or strength");
    const double start = e.time_s + static_cast<double>(origin) / fs;
    const double strength = std::max(0.0, e.strength);
    // The per-press randomisation depends on the event itself (kind, time), not on call order.
    const uint64_t stream = 16 + 4 * static_cast<uint64_t>(std::llround(std::max(0.0, e.time_s) * 1e7)) +
                            static_cast<uint64_t>(e.kind);
    Generator g = Generator::derive(seed, stream);
    switch (e.kind) {
      case AcousticEventKind::Snap:
        insert_voice(make_click(start, strength, g));
        break;
      case AcousticEventKind::Release:
        insert_voice(make_click(start, sound.release_gain * strength, g));
        break;
      case AcousticEventKind::ContactOnset:
        insert_voice(make_knock(start, sound.tap_gain * strength, 700, 5000, 0.0008, 0.002, 3, g));
        break;
      case AcousticEventKind::BottomOut:
        insert_voice(make_knock(start, sound.bottom_out_gain * strength, 400, 1800, 0.002, 0.005, 2, g));
        break;
    }
  }

  void spawn_distractor(double start_abs) {
    Generator g(distractor_rng.next_u64());
    const double gain = cfg.distractor_gain * g.uniform(0.3, 1.5);
    const uint64_t kind = g.uniform_int(3);
    if (kind == 0) {  // a foreign click: modes unrelated to the button's
      Voice v;
      v.start_s = start_abs;
      const int n_modes = 3 + static_cast<int>(g.uniform_int(3));
      for (int k = 0; k < n_modes; ++k)
        v.partials.push_back({g.uniform(1500, 9000), g.uniform(0.0015, 0.006), gain * g.uniform(0.3, 1.0) / n_modes * 2,
                              g.uniform(0.0, kTwoPi)});
      v.noise_amp = 0.2 * gain;
      v.noise_decay_s = 0.0005;
      v.noise_rng = Generator(g.next_u64());
      insert_voice(std::move(v));
    } else if (kind == 1) {  // a knock on the table
      insert_voice(make_knock(start_abs, gain, 120, 800, 0.008, 0.03, 3, g));
    } else {  // voice-like burst: harmonics of f0 weighted by three formant resonances
      Voice v;
      v.start_s = start_abs;
      v.hann_s = g.uniform(0.25, 0.8);
      const double f0 = g.uniform(90, 260);
      const double formants[3] = {g.uniform(300, 900), g.uniform(900, 2500), g.uniform(2300, 3200)};
      const double bw[3] = {g.uniform(80, 160), g.uniform(100, 200), g.uniform(150, 250)};
      std::vector<Partial> ps;
      double total = 0;
      for (int h = 1; h * f0 < 4000; ++h) {
        const double f = h * f0;
        double w = 0;
        for (int k = 0; k < 3; ++k) w += 1.0 / (1.0 + std::pow((f - formants[k]) / bw[k], 2)) / (k + 1);
        ps.push_back({f, 0.0, w, g.uniform(0.0, kTwoPi)});
        total += w;
      }
      double w_max = 0;
      for (const Partial& p : ps) w_max = std::max(w_max, p.amplitude);
      for (Partial& p : ps)
        if (p.amplitude > 0.02 * w_max) v.partials.push_back({p.freq_hz, 0.0, p.amplitude * gain / total * 2.0, p.phase});
      insert_voice(std::move(v));
    }
    distractor_abs_s.push_back(start_abs);
    ++distractor_count;
  }

  // Produces absolute samples [n, n_end); states (episode time) apply from their time on.
  void render(int64_t n_end, bool episode, std::vector<float>& out) {
    out.reserve(out.size() + static_cast<size_t>(std::max<int64_t>(0, n_end - n)));
    for (; n < n_end; ++n) {
      const double t_abs = static_cast<double>(n) / fs;
      if (episode) {
        const double t_ep = static_cast<double>(n - origin) / fs;
        while (pending_next < pending.size() && pending[pending_next].time_s <= t_ep) {
          state = pending[pending_next++];
          have_state = true;
        }
      }
      while (t_abs >= next_distractor_s) {
        spawn_distractor(next_distractor_s);
        next_distractor_s += draw_interarrival();
      }

      // room noise: white + low-passed (coloured)
      const double w1 = room_rng.normal(), w2 = room_rng.normal();
      room_lp += room_lp_a * (w2 - room_lp);
      double x = room_rms * (std::sqrt(0.3) * w1 + std::sqrt(0.7) * room_lp_norm * room_lp);

      // motor: level and pitch follow |v|
      const double speed = have_state ? std::hypot(state.eef_velocity_mps[0], state.eef_velocity_mps[1],
                                                   state.eef_velocity_mps[2])
                                      : 0.0;
      const double target_level = std::min(speed / cfg.motor_full_speed_mps, 1.0);
      const double target_f0 = (cfg.motor_base_hz + cfg.motor_hz_per_mps * speed) * motor_pitch;
      motor_level += smooth_a * (target_level - motor_level);
      motor_f0 += smooth_a * (target_f0 - motor_f0);
      motor_phase += kTwoPi * motor_f0 / fs;
      if (motor_phase > kTwoPi) motor_phase -= kTwoPi;
      // harmonics 1..4 from sin/cos of the fundamental (multiple-angle identities)
      const double s1 = std::sin(motor_phase), c1 = std::cos(motor_phase);
      const double s2 = 2 * s1 * c1, c2 = 1 - 2 * s1 * s1;
      const double hum = s1 + 0.5 * s2 + 0.33 * s1 * (3 - 4 * s1 * s1) + 0.25 * 2 * s2 * c2;
      const double mnoise = motor_svf.process(
          motor_rng.normal(), Svf::coefficient(cfg.motor_noise_center_hz * (0.6 + 0.8 * motor_level), fs), 0.7);
      x += motor_level * (cfg.motor_hum_gain * hum + cfg.motor_noise_gain * mnoise);

      // rubbing: band-passed noise ~ sliding speed x contact force
      const double rub_target =
          have_state ? cfg.rub_gain * std::max(0.0, state.sliding_speed_mps) * std::max(0.0, state.contact_force_n) : 0.0;
      rub_level += smooth_a * (rub_target - rub_level);
      x += rub_level * rub_svf.process(rub_rng.normal(), rub_coef, 0.5);

      // discrete sources (sorted by start; a voice not yet started contributes nothing)
      for (Voice& v : voices) {
        if (v.start_s > t_abs) break;
        if (t_abs < v.end_s) x += v.sample(t_abs);
      }
      if (!voices.empty() && (n & 255) == 0)
        voices.erase(std::remove_if(voices.begin(), voices.end(), [&](const Voice& v) { return v.end_s <= t_abs; }),
                     voices.end());

      // mic response and quantisation
      const double y = lp.process(hp.process(x));
      double q = std::nearbyint(y * quant_scale);
      q = std::clamp(q, -quant_scale, quant_scale - 1.0);
      out.push_back(static_cast<float>(q / quant_scale));
    }
  }
};

Microphone::Microphone(const MicrophoneConfig& config, const ClickSound& sound, uint64_t seed)
    : impl_(std::make_unique<Impl>(config, sound, seed)) {}
Microphone::~Microphone() = default;
Microphone::Microphone(Microphone&&) noexcept = default;
Microphone& Microphone::operator=(Microphone&&) noexcept = default;

void Microphone::synthesize_idle(double duration_s, std::vector<float>& out) {
  Impl& m = *impl_;
  if (m.origin >= 0) throw Error("Microphone::synthesize_idle: called after synthesize() (the pre-roll comes first)");
  if (!(duration_s >= 0) || !std::isfinite(duration_s))
    throw Error("Microphone::synthesize_idle: duration must be finite and >= 0, got " + std::to_string(duration_s));
  m.render(m.n + std::llround(duration_s * m.fs), false, out);
}

void Microphone::synthesize(const std::vector<AcousticState>& states, const std::vector<AcousticEvent>& events,
                            double t_end_s, std::vector<float>& out) {
  Impl& m = *impl_;
  if (!std::isfinite(t_end_s)) throw Error("Microphone::synthesize: t_end_s must be finite");
  if (m.origin < 0) m.origin = m.n;
  std::vector<AcousticEvent> sorted = events;
  std::stable_sort(sorted.begin(), sorted.end(),
                   [](const AcousticEvent& a, const AcousticEvent& b) { return a.time_s < b.time_s; });
  for (const AcousticEvent& e : sorted) m.add_event(e);
  m.pending.erase(m.pending.begin(), m.pending.begin() + static_cast<std::ptrdiff_t>(m.pending_next));
  m.pending_next = 0;
  for (const AcousticState& s : states) {
    if (!m.pending.empty() && s.time_s < m.pending.back().time_s)
      throw Error("Microphone::synthesize: states must be in ascending time (got " + std::to_string(s.time_s) +
                  " s after " + std::to_string(m.pending.back().time_s) + " s)");
    m.pending.push_back(s);
  }
  m.render(m.origin + std::llround(t_end_s * m.fs), true, out);
}

int64_t Microphone::samples_synthesized() const { return impl_->origin < 0 ? 0 : impl_->n - impl_->origin; }

std::vector<double> Microphone::distractor_times_s() const {
  std::vector<double> r;
  const double origin_s = static_cast<double>(impl_->origin < 0 ? impl_->n : impl_->origin) / impl_->fs;
  for (double t : impl_->distractor_abs_s) r.push_back(t - origin_s);
  return r;
}

double Microphone::room_noise_rms() const { return impl_->room_rms; }

}  // namespace ipress::audio
