#include "ipress/data/summary.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "ipress/base/metrics.h"
#include "ipress/data/dataset.h"

namespace ipress::data {

PolicyInputScore score_policy_input(const DatasetReader& reader) {
  PolicyInputScore s;
  std::vector<double> latencies;
  bool first = true;
  for (const std::string& name : reader.episodes()) {
    const h5::Group g = reader.episode_group(name);
    std::string kind;
    int64_t dim = 0;
    std::vector<float> input;
    if (const auto d = checked_policy_input(g)) {
      kind = d->attr_string("kind");
      dim = static_cast<int64_t>(d->shape()[1]);
      if (kind == "predicted_state") input = d->read<float>();
    }
    if (first) {
      s.kind = kind;
      s.dim = dim;
      first = false;
    } else if (kind != s.kind || dim != s.dim) {
      s.kind = "mixed";
      s.dim = 0;
    }
    if (input.empty()) continue;
    const int64_t press = g.attr_int("press_step"), T = static_cast<int64_t>(input.size());
    bool early = false;
    int64_t first_hit = -1;
    for (int64_t t = 0; t < T; ++t) {
      if (input[static_cast<size_t>(t)] < 0.5f) continue;
      if (press < 0 || t < press) early = true;
      else if (first_hit < 0) first_hit = t;
    }
    s.early_positive += early ? 1 : 0;
    if (press < 0) continue;
    if (first_hit >= 0) {
      ++s.detected;
      latencies.push_back(static_cast<double>(first_hit - press));
    } else {
      ++s.missed;
    }
  }
  if (!s.scores_detector()) s.early_positive = s.detected = s.missed = 0;
  if (!latencies.empty()) s.latency_median_steps = ipress::quantile(latencies, 0.5);
  return s;
}

std::string format_detector_score(const PolicyInputScore& s, int64_t episodes) {
  if (!s.scores_detector()) return "";
  char latency[64] = "", buf[256];
  if (s.detected > 0) std::snprintf(latency, sizeof latency, ", median latency %g steps", s.latency_median_steps);
  std::snprintf(buf, sizeof buf, "positive before the press in %lld of %lld rollouts; %lld of %lld presses detected%s",
                static_cast<long long>(s.early_positive), static_cast<long long>(episodes),
                static_cast<long long>(s.detected), static_cast<long long>(s.detected + s.missed), latency);
  return buf;
}

DatasetSummary summarize_dataset(const std::string& path) {
  validate_dataset(path);
  const DatasetReader r(path);
  DatasetSummary s;
  s.path = path;
  s.kind = kind_name(r.info().kind);
  s.ipress_version = r.info().ipress_version;
  s.schema_version = r.info().schema_version;
  s.control_rate_hz = r.info().control_rate_hz;
  s.mic_rate_hz = r.info().mic_rate_hz;
  s.ft_rate_hz = r.info().ft_rate_hz;
  s.train = static_cast<int64_t>(r.mask("train").size());
  s.valid = static_cast<int64_t>(r.mask("valid").size());
  std::vector<double> peaks;
  for (const std::string& name : r.episodes()) {
    const EpisodeMeta m = r.meta(name);
    if (s.episodes == 0) {
      s.image_height = m.image_height;
      s.image_width = m.image_width;
      s.preroll_seconds = static_cast<double>(m.mic_preroll_samples) / s.mic_rate_hz;
    }
    ++s.episodes;
    s.steps += m.num_samples;
    s.protective_stops += m.protective_stop ? 1 : 0;
    s.timeouts += m.timeout ? 1 : 0;
    if (m.success) {
      ++s.successes;
      peaks.push_back(m.peak_fz_n);
    }
    ++s.button_types[m.button_type];
    s.audio_seconds += static_cast<double>(m.mic_samples) / s.mic_rate_hz;
  }
  s.policy_input = score_policy_input(r);
  if (!peaks.empty()) {
    s.peak_fz_q25_n = ipress::quantile(peaks, 0.25);
    s.peak_fz_median_n = ipress::quantile(peaks, 0.5);
    s.peak_fz_q75_n = ipress::quantile(peaks, 0.75);
    s.peak_fz_min_n = *std::min_element(peaks.begin(), peaks.end());
    s.peak_fz_max_n = *std::max_element(peaks.begin(), peaks.end());
  }
  return s;
}

std::string format_summary(const DatasetSummary& s) {
  std::string out;
  char buf[512];
  auto line = [&](const char* fmt, auto... args) {
    std::snprintf(buf, sizeof buf, fmt, args...);
    out += buf;
    out += "\n";
  };
  line("file:            %s", s.path.c_str());
  line("kind:            %s (schema version %d, written by ipress %s)", s.kind.c_str(), s.schema_version,
       s.ipress_version.c_str());
  line("episodes:        %lld (train %lld, valid %lld)", static_cast<long long>(s.episodes),
       static_cast<long long>(s.train), static_cast<long long>(s.valid));
  line("steps:           %lld (%.1f per episode, %.1f s at %g Hz)", static_cast<long long>(s.steps),
       s.episodes ? static_cast<double>(s.steps) / s.episodes : 0.0,
       s.episodes ? static_cast<double>(s.steps) / s.episodes / s.control_rate_hz : 0.0, s.control_rate_hz);
  line("success:         %lld/%lld (%.1f %%), protective stops %lld, timeouts %lld", static_cast<long long>(s.successes),
       static_cast<long long>(s.episodes), s.episodes ? 100.0 * s.successes / s.episodes : 0.0,
       static_cast<long long>(s.protective_stops), static_cast<long long>(s.timeouts));
  if (s.successes > 0)
    line("peak Fz [N]:     median %.2f, quartiles %.2f / %.2f, range %.2f .. %.2f (successful episodes)",
         s.peak_fz_median_n, s.peak_fz_q25_n, s.peak_fz_q75_n, s.peak_fz_min_n, s.peak_fz_max_n);
  else
    line("peak Fz [N]:     - (no successful episode)");
  std::string types;
  for (const auto& [name, n] : s.button_types) types += (types.empty() ? "" : ", ") + name + " (" + std::to_string(n) + ")";
  line("button types:    %s", types.c_str());
  line("wrist camera:    %lldx%lld RGB", static_cast<long long>(s.image_height), static_cast<long long>(s.image_width));
  line("microphone:      %.1f s at %g Hz in total (pre-roll %.2f s per episode)", s.audio_seconds, s.mic_rate_hz,
       s.preroll_seconds);
  line("F/T sensor:      %g Hz", s.ft_rate_hz);
  if (!s.policy_input.kind.empty())
    line("policy input:    %s (%lld values per step; obs/policy_input)", s.policy_input.kind.c_str(),
         static_cast<long long>(s.policy_input.dim));
  const std::string detector = format_detector_score(s.policy_input, s.episodes);
  if (!detector.empty()) line("click detector:  %s", detector.c_str());
  line("schema check:    ok");
  return out;
}

}  // namespace ipress::data
