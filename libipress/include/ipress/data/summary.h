#pragma once
// What `ipress inspect` prints: a validated summary of a demonstration or rollout file.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace ipress::data {

struct DatasetSummary {
  std::string path, kind, ipress_version;
  int schema_version = 0;
  int64_t episodes = 0, steps = 0, successes = 0, protective_stops = 0, timeouts = 0;
  int64_t train = 0, valid = 0;  // mask sizes
  // peak Fz [N] over the successful episodes (numpy-style linear quantiles); 0 if none
  double peak_fz_q25_n = 0, peak_fz_median_n = 0, peak_fz_q75_n = 0, peak_fz_min_n = 0, peak_fz_max_n = 0;
  std::map<std::string, int64_t> button_types;  // name -> episodes
  int64_t image_height = 0, image_width = 0;    // of the first episode
  double control_rate_hz = 0, mic_rate_hz = 0, ft_rate_hz = 0;
  double audio_seconds = 0;   // all mic samples of all episodes (pre-roll included)
  double preroll_seconds = 0; // of the first episode
  // rollouts of `evaluate`: what the policy received besides the image (obs/policy_input); kind ""
  // when no episode has it, "mixed" when they differ
  std::string policy_input_kind;
  int64_t policy_input_dim = 0;
  // kind "predicted_state" (soft-sensor): the click detector's decisions against the instrumented
  // button. Early = positive before the first reported press (or at all, in a rollout that never
  // pressed); latency = steps from the press to the first positive at or after it.
  int64_t detector_early_positive = 0, detector_detected = 0, detector_missed = 0;
  double detector_latency_median_steps = 0;
};

/// Validates the file (data/dataset.h validate_dataset; ipress::Error on any problem) and summarises it.
DatasetSummary summarize_dataset(const std::string& path);
/// Human-readable multi-line text of a summary.
std::string format_summary(const DatasetSummary& s);
/// Linear-interpolation quantile (numpy's default) of an unsorted sample; q in [0, 1]; empty -> 0.
double quantile(std::vector<double> values, double q);

}  // namespace ipress::data
