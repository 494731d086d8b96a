// Procedural generic sound-event corpus (ast/corpus.h).
#include "ipress/ast/corpus.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "ipress/audio/resample.h"
#include "ipress/audio/wav.h"
#include "ipress/base/error.h"
#include "ipress/base/rng.h"

namespace ipress::ast {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kFs = kCorpusRateHz;
constexpr int kN = kCorpusClipSamples;

using Buf = std::vector<float>;

double log_uniform(Generator& g, double lo, double hi) { return std::exp(g.uniform(std::log(lo), std::log(hi))); }
int64_t rand_start(Generator& g, double dur_s) {
  const int64_t len = static_cast<int64_t>(dur_s * kFs);
  return static_cast<int64_t>(g.uniform(0.0, static_cast<double>(std::max<int64_t>(1, kN - len / 2))));
}
// Attack/release envelope for sample i of a len-sample event.
double envelope(int64_t i, int64_t len, double attack_s, double release_s) {
  const double a = attack_s * kFs, r = release_s * kFs;
  double e = 1.0;
  if (i < a) e = i / a;
  if (len - i < r) e = std::min(e, (len - i) / r);
  return std::max(0.0, e);
}
void add_at(Buf& x, int64_t start, const std::vector<double>& ev, double gain) {
  for (size_t i = 0; i < ev.size(); ++i) {
    const int64_t k = start + static_cast<int64_t>(i);
    if (k >= 0 && k < kN) x[static_cast<size_t>(k)] += static_cast<float>(gain * ev[i]);
  }
}
// Pink-ish noise: sum of one-pole low-passed white noises at octave-spaced corners.
std::vector<double> pink(Generator& g, int64_t n) {
  std::vector<double> y(static_cast<size_t>(n));
  double s[6] = {0, 0, 0, 0, 0, 0};
  const double fc[6] = {20, 80, 320, 1280, 5120, 8000};
  double a[6];
  for (int j = 0; j < 6; ++j) a[j] = std::exp(-2 * kPi * fc[j] / kFs);
  for (int64_t i = 0; i < n; ++i) {
    double v = 0;
    for (int j = 0; j < 6; ++j) {
      s[j] = a[j] * s[j] + (1 - a[j]) * g.normal() * std::sqrt(fc[j]);
      v += s[j];
    }
    y[static_cast<size_t>(i)] = v * 0.05;
  }
  return y;
}
std::vector<double> brown(Generator& g, int64_t n) {
  std::vector<double> y(static_cast<size_t>(n));
  double s = 0;
  for (int64_t i = 0; i < n; ++i) { s = 0.998 * s + 0.05 * g.normal(); y[static_cast<size_t>(i)] = s; }
  return y;
}
// Two-pole resonator in place.
void resonate(std::vector<double>& x, double f, double bw_hz) {
  const double r = std::exp(-kPi * bw_hz / kFs), c = 2 * r * std::cos(2 * kPi * f / kFs);
  double y1 = 0, y2 = 0;
  const double norm = (1 - r);
  for (double& v : x) {
    const double y = norm * v + c * y1 - r * r * y2;
    y2 = y1;
    y1 = y;
    v = y;
  }
}

void tone(Buf& x, Generator& g, bool harmonic) {
  const int events = 1 + static_cast<int>(g.uniform_int(3));
  for (int e = 0; e < events; ++e) {
    const double dur = g.uniform(0.2, 2.5), f0 = harmonic ? log_uniform(g, 80, 800) : log_uniform(g, 100, 5000);
    const int nh = harmonic ? 3 + static_cast<int>(g.uniform_int(6)) : 1;
    const int64_t len = static_cast<int64_t>(dur * kFs);
    std::vector<double> ev(static_cast<size_t>(len));
    for (int h = 1; h <= nh; ++h) {
      if (f0 * h > 7500) break;
      const double ph = g.uniform(0, 2 * kPi), amp = 1.0 / h;
      for (int64_t i = 0; i < len; ++i) ev[static_cast<size_t>(i)] += amp * std::sin(2 * kPi * f0 * h * i / kFs + ph);
    }
    for (int64_t i = 0; i < len; ++i) ev[static_cast<size_t>(i)] *= envelope(i, len, 0.01, 0.05);
    add_at(x, rand_start(g, dur), ev, g.uniform(0.3, 1.0));
  }
}

void chirp(Buf& x, Generator& g, bool up) {
  const int events = 1 + static_cast<int>(g.uniform_int(2));
  for (int e = 0; e < events; ++e) {
    const double dur = g.uniform(0.3, 2.0);
    double f0 = log_uniform(g, 150, 1000), f1 = f0 * log_uniform(g, 2.5, 8.0);
    f1 = std::min(f1, 7500.0);
    if (!up) std::swap(f0, f1);
    const int64_t len = static_cast<int64_t>(dur * kFs);
    std::vector<double> ev(static_cast<size_t>(len));
    double ph = 0;
    for (int64_t i = 0; i < len; ++i) {
      const double f = f0 * std::pow(f1 / f0, static_cast<double>(i) / len);
      ph += 2 * kPi * f / kFs;
      ev[static_cast<size_t>(i)] = std::sin(ph) * envelope(i, len, 0.01, 0.03);
    }
    add_at(x, rand_start(g, dur), ev, g.uniform(0.3, 1.0));
  }
}

void noise_burst(Buf& x, Generator& g, int colour) {
  const int events = 1 + static_cast<int>(g.uniform_int(4));
  for (int e = 0; e < events; ++e) {
    const double dur = g.uniform(0.08, 1.0);
    const int64_t len = static_cast<int64_t>(dur * kFs);
    std::vector<double> ev = colour == 0 ? std::vector<double>(static_cast<size_t>(len)) : colour == 1 ? pink(g, len) : brown(g, len);
    if (colour == 0)
      for (double& v : ev) v = g.normal() * 0.3;
    for (int64_t i = 0; i < len; ++i) ev[static_cast<size_t>(i)] *= envelope(i, len, 0.005, 0.03);
    add_at(x, rand_start(g, dur), ev, g.uniform(0.3, 1.0));
  }
}

// The modal families (corpus_modal_ranges(), checked against the cell's click sounds by the tests):
// frequency [Hz] and 1/e decay [s] ranges of every damped sinusoid drawn below.
struct Range {
  double flo, fhi, dlo, dhi;
};
constexpr Range kWood{150, 7600, 0.012, 0.06};     // a struck wooden object: short, low
constexpr Range kMetal{400, 7600, 0.08, 1.2};      // metal: long ring
constexpr Range kGlass{1500, 7600, 0.02, 0.4};     // glass: high, medium ring
constexpr Range kDrop{1500, 7600, 0.012, 0.03};    // a rain drop's bubble resonance (rising)
constexpr Range kTick{1500, 7600, 0.0002, 0.0009}; // a clock tick: sharp, sub-millisecond
constexpr Range kKeyClick = kTick;                 // a key's click
constexpr Range kKeyBody{200, 1000, 0.003, 0.015}; // a key's body thump

// Modal synthesis: a struck object = sum of exponentially decaying inharmonic modes.
void impact(Buf& x, Generator& g, int material) {
  const int events = 1 + static_cast<int>(g.uniform_int(4));
  const Range& r = material == 0 ? kWood : material == 1 ? kMetal : kGlass;
  const double fhi_base = material == 0 ? 1500 : material == 1 ? 6000 : 7000;
  const double dhi_base = material == 0 ? 0.06 : material == 1 ? 1.2 : 0.4;
  const double base = log_uniform(g, r.flo, fhi_base / 3);
  const int modes = 4 + static_cast<int>(g.uniform_int(6));
  std::vector<double> f(modes), d(modes), a(modes);
  for (int m = 0; m < modes; ++m) {
    f[m] = std::clamp(base * (m == 0 ? 1.0 : g.uniform(1.2, 6.0)), r.flo, r.fhi);
    d[m] = std::clamp(g.uniform(r.dlo, r.dhi) / (1 + 0.3 * m), r.dlo, r.dhi);
    a[m] = g.uniform(0.2, 1.0) / (1 + m);
  }
  for (int e = 0; e < events; ++e) {
    const double dur = std::min(2.5, 5 * dhi_base);
    const int64_t len = static_cast<int64_t>(dur * kFs);
    std::vector<double> ev(static_cast<size_t>(len));
    for (int m = 0; m < modes; ++m) {
      const double ph = g.uniform(0, 2 * kPi);
      for (int64_t i = 0; i < len; ++i) {
        const double t = i / kFs;
        ev[static_cast<size_t>(i)] += a[m] * std::exp(-t / d[m]) * std::sin(2 * kPi * f[m] * t + ph);
      }
    }
    for (int64_t i = 0; i < std::min<int64_t>(len, 40); ++i) ev[static_cast<size_t>(i)] += 0.3 * g.normal() * (1 - i / 40.0);
    add_at(x, static_cast<int64_t>(g.uniform(0, kN * 0.9)), ev, g.uniform(0.3, 1.0));
  }
}

void engine(Buf& x, Generator& g) {
  const double f0 = g.uniform(25, 150), fm = g.uniform(0.1, 1.0), depth = g.uniform(0.0, 0.15);
  const int nh = 6 + static_cast<int>(g.uniform_int(10));
  std::vector<double> amp(nh);
  for (int h = 0; h < nh; ++h) amp[h] = g.uniform(0.2, 1.0) / (1 + 0.5 * h);
  const double fire = f0 * g.uniform(0.25, 1.0);
  std::vector<double> ph(nh, 0.0);
  std::vector<double> noise = brown(g, kN);
  for (int64_t i = 0; i < kN; ++i) {
    const double t = i / kFs;
    const double f = f0 * (1 + depth * std::sin(2 * kPi * fm * t));
    double v = 0;
    for (int h = 0; h < nh; ++h) {
      ph[h] += 2 * kPi * f * (h + 1) / kFs;
      if (f * (h + 1) < 7500) v += amp[h] * std::sin(ph[h]);
    }
    v *= 0.7 + 0.3 * std::sin(2 * kPi * fire * t);
    x[static_cast<size_t>(i)] += static_cast<float>(0.3 * v + 0.1 * noise[static_cast<size_t>(i)]);
  }
}

void rain(Buf& x, Generator& g) {
  const double rate = g.uniform(40, 400);
  std::vector<double> bed = pink(g, kN);
  for (int64_t i = 0; i < kN; ++i) x[static_cast<size_t>(i)] += static_cast<float>(0.05 * bed[static_cast<size_t>(i)]);
  const int64_t drops = static_cast<int64_t>(rate * 3);
  for (int64_t d = 0; d < drops; ++d) {
    // the resonance rises by up to half over the drop, staying inside kDrop
    const double f = log_uniform(g, kDrop.flo, kDrop.fhi / 1.5), dec = g.uniform(kDrop.dlo, kDrop.dhi);
    const int64_t len = static_cast<int64_t>(5 * dec * kFs);
    std::vector<double> ev(static_cast<size_t>(len));
    double ph = 0;
    for (int64_t i = 0; i < len; ++i) {
      const double t = i / kFs;
      ph += 2 * kPi * f * (1 + 0.5 * t / (5 * dec)) / kFs;
      ev[static_cast<size_t>(i)] = std::exp(-t / dec) * std::sin(ph);
    }
    add_at(x, static_cast<int64_t>(g.uniform(0, kN)), ev, g.uniform(0.05, 0.4));
  }
}

void vowels(Buf& x, Generator& g) {
  static const double kFormants[8][3] = {{730, 1090, 2440}, {270, 2290, 3010}, {300, 870, 2240}, {530, 1840, 2480},
                                         {660, 1720, 2410}, {570, 840, 2410}, {440, 1020, 2240}, {490, 1350, 1690}};
  const int syll = 2 + static_cast<int>(g.uniform_int(5));
  const double f0 = g.uniform(90, 260);
  int64_t pos = static_cast<int64_t>(g.uniform(0, 0.5 * kFs));
  for (int s = 0; s < syll && pos < kN; ++s) {
    const double dur = g.uniform(0.12, 0.45);
    const int64_t len = static_cast<int64_t>(dur * kFs);
    const int v = static_cast<int>(g.uniform_int(8));
    std::vector<double> src(static_cast<size_t>(len));
    double ph = 0;
    const double vib = g.uniform(3, 7), glide = g.uniform(-0.2, 0.2);
    for (int64_t i = 0; i < len; ++i) {
      const double t = i / kFs;
      const double f = f0 * (1 + glide * t / dur) * (1 + 0.02 * std::sin(2 * kPi * vib * t));
      ph += f / kFs;
      if (ph >= 1) { ph -= 1; src[static_cast<size_t>(i)] = 1.0; }
    }
    std::vector<double> out(static_cast<size_t>(len), 0.0);
    for (int k = 0; k < 3; ++k) {
      std::vector<double> b = src;
      resonate(b, kFormants[v][k] * g.uniform(0.9, 1.1), 60 + 40 * k);
      resonate(b, kFormants[v][k], 80 + 40 * k);
      for (int64_t i = 0; i < len; ++i) out[static_cast<size_t>(i)] += b[static_cast<size_t>(i)] / (1 + k);
    }
    for (int64_t i = 0; i < len; ++i) out[static_cast<size_t>(i)] *= envelope(i, len, 0.02, 0.04);
    add_at(x, pos, out, 20.0);
    pos += len + static_cast<int64_t>(g.uniform(0.03, 0.25) * kFs);
  }
}

// A short transient: a damped sinusoid (f, dec) with a noise burst of noise_ms at its start.
std::vector<double> transient(Generator& g, double f, double dec, double noise_ms) {
  const int64_t len = static_cast<int64_t>((5 * dec + noise_ms / 1000) * kFs) + 1;
  std::vector<double> ev(static_cast<size_t>(len));
  const int64_t nn = static_cast<int64_t>(noise_ms / 1000 * kFs);
  for (int64_t i = 0; i < len; ++i) {
    const double t = i / kFs;
    ev[static_cast<size_t>(i)] = std::exp(-t / dec) * std::sin(2 * kPi * f * t) + (i < nn ? 0.5 * g.normal() * (1.0 - double(i) / nn) : 0.0);
  }
  return ev;
}

// The span [t0, t1) of a texture's events: the whole clip, or (brief, a mixture's foreground) a
// stretch of 0.05-0.6 s starting at a random time, its first event at its start.
void event_span(Generator& g, bool brief, double first_max, double& t0, double& t1) {
  if (!brief) { t0 = g.uniform(0, first_max); t1 = 3.0; return; }
  const double span = g.uniform(0.05, 0.6);
  t0 = g.uniform(0, 3.0 - span);
  t1 = t0 + span;
}

void ticks(Buf& x, Generator& g, bool brief) {
  // tick and tock: two resonances of one clock, alternating
  const double period = 1.0 / g.uniform(1.0, 6.0);
  const double f_tick = log_uniform(g, kTick.flo, kTick.fhi), f_tock = log_uniform(g, kTick.flo, kTick.fhi);
  const double dec = g.uniform(kTick.dlo, kTick.dhi);
  double t, t1;
  event_span(g, brief, period, t, t1);
  bool alt = false;
  while (t < t1) {
    add_at(x, static_cast<int64_t>(t * kFs), transient(g, alt ? f_tock : f_tick, dec, 1.0), 1.0);
    alt = !alt;
    t += period;
  }
}

void typing(Buf& x, Generator& g, bool brief) {
  // each key: a sharp click over the key's body thump, at irregular intervals
  double t, t1;
  event_span(g, brief, 0.3, t, t1);
  const double f_click = log_uniform(g, kKeyClick.flo, kKeyClick.fhi), f_body = log_uniform(g, kKeyBody.flo, kKeyBody.fhi);
  while (t < t1) {
    const int64_t at = static_cast<int64_t>(t * kFs);
    add_at(x, at, transient(g, std::clamp(f_click * g.uniform(0.8, 1.25), kKeyClick.flo, kKeyClick.fhi),
                            g.uniform(kKeyClick.dlo, kKeyClick.dhi), g.uniform(3, 12)), g.uniform(0.3, 1.0));
    add_at(x, at, transient(g, std::clamp(f_body * g.uniform(0.8, 1.25), kKeyBody.flo, kKeyBody.fhi),
                            g.uniform(kKeyBody.dlo, kKeyBody.dhi), 0.0), g.uniform(0.2, 0.6));
    t += g.uniform(0.08, 0.35);
  }
}

}  // namespace

const std::vector<std::string>& corpus_classes() {
  static const std::vector<std::string> k = {"tone", "harmonic_tone", "chirp_up", "chirp_down", "white_noise_burst",
                                             "pink_noise_burst", "brown_noise_burst", "impact_wood", "impact_metal",
                                             "impact_glass", "engine_hum", "rain", "vowels", "clock_ticks", "typing"};
  return k;
}

const std::vector<ModalRange>& corpus_modal_ranges() {
  auto r = [](const char* name, const Range& v) { return ModalRange{name, v.flo, v.fhi, v.dlo, v.dhi}; };
  static const std::vector<ModalRange> k = {r("impact_wood", kWood),        r("impact_metal", kMetal),
                                            r("impact_glass", kGlass),      r("rain", kDrop),
                                            r("clock_ticks", kTick),        r("typing/click", kKeyClick),
                                            r("typing/body", kKeyBody)};
  return k;
}

namespace {

// One class's sound, unnormalised (brief: as a mixture's foreground).
Buf render(int label, Generator& g, bool brief) {
  Buf x(kN, 0.0f);
  switch (label) {
    case 0: tone(x, g, false); break;
    case 1: tone(x, g, true); break;
    case 2: chirp(x, g, true); break;
    case 3: chirp(x, g, false); break;
    case 4: noise_burst(x, g, 0); break;
    case 5: noise_burst(x, g, 1); break;
    case 6: noise_burst(x, g, 2); break;
    case 7: impact(x, g, 0); break;
    case 8: impact(x, g, 1); break;
    case 9: impact(x, g, 2); break;
    case 10: engine(x, g); break;
    case 11: rain(x, g); break;
    case 12: vowels(x, g); break;
    case 13: ticks(x, g, brief); break;
    default: typing(x, g, brief); break;
  }
  return x;
}

double peak_of(const Buf& x) {
  double peak = 0;
  for (float v : x) peak = std::max(peak, static_cast<double>(std::abs(v)));
  return peak > 0 ? peak : 1.0;
}

// Peak-normalise the event(s), add a pink background at the drawn SNR, scale to a random gain.
void finish(Buf& x, Generator& g, const CorpusOptions& options) {
  const double peak = peak_of(x);
  double power = 0;
  int64_t active = 0;
  for (float v : x)
    if (std::abs(v) > 1e-4) { power += static_cast<double>(v) * v; ++active; }
  const double sig_power = active > 0 ? power / active / (peak * peak) : 1e-6;
  const double snr_db = g.uniform(options.snr_db_min, options.snr_db_max);
  std::vector<double> bg = pink(g, kN);
  double bg_power = 0;
  for (double v : bg) bg_power += v * v;
  bg_power /= kN;
  const double bg_gain = std::sqrt(sig_power / std::pow(10.0, snr_db / 10.0) / std::max(bg_power, 1e-12));
  std::vector<double> y(kN);
  double peak2 = 0;
  for (int i = 0; i < kN; ++i) {
    y[i] = x[i] / peak + bg_gain * bg[i];
    peak2 = std::max(peak2, std::abs(y[i]));
  }
  const double gain = g.uniform(0.05, 0.9) / std::max(peak2, 1e-9);
  for (int i = 0; i < kN; ++i) x[i] = static_cast<float>(std::clamp(y[i] * gain, -1.0, 0.99999));
}

int checked_label(int label) {
  const int nc = static_cast<int>(corpus_classes().size());
  if (label < 0 || label >= nc) throw Error("corpus: class " + std::to_string(label) + " out of range [0, " + std::to_string(nc) + ")");
  return label;
}

}  // namespace

std::vector<float> synthesize(int label, uint64_t seed, uint64_t stream, const CorpusOptions& options) {
  Generator g = Generator::derive(seed, stream);
  Buf x = render(checked_label(label), g, false);
  finish(x, g, options);
  return x;
}

MixedClip synthesize_mixture(int label, uint64_t seed, uint64_t stream, const CorpusOptions& options) {
  const int nc = static_cast<int>(corpus_classes().size());
  Generator g = Generator::derive(seed, stream);
  MixedClip c;
  c.labels.push_back(checked_label(label));
  Buf x = render(label, g, false);
  const double base_peak = peak_of(x);
  for (float& v : x) v = static_cast<float>(v / base_peak);
  // up to two foregrounds of other classes, the second only with the first
  for (int f = 0; f < 2 && g.uniform() < options.mix_probability; ++f) {
    int other = 0;
    do other = static_cast<int>(g.uniform_int(static_cast<uint64_t>(nc)));
    while (std::find(c.labels.begin(), c.labels.end(), other) != c.labels.end());
    c.labels.push_back(other);
    Buf fg = render(other, g, true);
    const double gain = std::pow(10.0, g.uniform(options.foreground_db_min, options.foreground_db_max) / 20.0) / peak_of(fg);
    for (int i = 0; i < kN; ++i) x[i] += static_cast<float>(gain * fg[i]);
  }
  finish(x, g, options);
  c.samples = std::move(x);
  return c;
}

std::vector<float> corpus_clip(int64_t k, const CorpusOptions& options) {
  if (k < 0) throw Error("corpus: clip index " + std::to_string(k) + " is negative");
  const int64_t nc = static_cast<int64_t>(corpus_classes().size());
  return synthesize(static_cast<int>(k % nc), options.seed, static_cast<uint64_t>(k), options);
}

MixedClip corpus_mixture(int64_t k, const CorpusOptions& options) {
  if (k < 0) throw Error("corpus: clip index " + std::to_string(k) + " is negative");
  const int64_t nc = static_cast<int64_t>(corpus_classes().size());
  return synthesize_mixture(static_cast<int>(k % nc), options.seed, static_cast<uint64_t>(k), options);
}

FolderCorpus load_folder_corpus(const std::string& dir) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(dir)) throw Error(dir + ": not a directory (expected one subfolder of WAV files per class)");
  FolderCorpus c;
  std::vector<fs::path> classes;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_directory()) classes.push_back(e.path());
  std::sort(classes.begin(), classes.end());
  if (classes.size() < 2) throw Error(dir + ": needs at least 2 class subfolders, found " + std::to_string(classes.size()));
  for (const fs::path& cp : classes) {
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(cp)) {
      std::string ext = e.path().extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
      if (e.is_regular_file() && (ext == ".wav" || ext == ".flac")) files.push_back(e.path());
    }
    std::sort(files.begin(), files.end());
    if (files.empty()) throw Error(cp.string() + ": class folder has no WAV files");
    const int label = static_cast<int>(c.classes.size());
    c.classes.push_back(cp.filename().string());
    for (const fs::path& f : files) {
      audio::Audio a = audio::read_wav(f.string());
      std::vector<float> s = a.sample_rate_hz == kFs ? a.samples : audio::resample(a.samples, a.sample_rate_hz, kFs);
      s.resize(kN, 0.0f);
      c.clips.push_back(std::move(s));
      c.labels.push_back(label);
    }
  }
  return c;
}

}  // namespace ipress::ast
