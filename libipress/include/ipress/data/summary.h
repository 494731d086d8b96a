#pragma once
// What `ipress inspect` prints: a validated summary of a demonstration or rollout file.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace ipress::data {

class DatasetReader;

// What the policy of a rollout file received besides the image (obs/policy_input, SCHEMA.md).
struct PolicyInputScore {
  std::string kind;  // "" when no episode has it, "mixed" when the episodes differ
  int64_t dim = 0;
  // kind "predicted_state" (soft-sensor): the click detector's decisions against the instrumented
  // button. Early = positive before the first reported press (or at all, in a rollout that never
  // pressed); latency = steps from the press to the first positive at or after it.
  int64_t early_positive = 0, detected = 0, missed = 0;
  double latency_median_steps = 0;  // over the detected presses; 0 when none
  bool scores_detector() const { return kind == "predicted_state"; }
};

/// Reads and checks obs/policy_input of every episode (data::checked_policy_input; ipress::Error
/// naming the file for a malformed one).
PolicyInputScore score_policy_input(const DatasetReader& reader);
/// "positive before the press in 23 of 40 rollouts; 5 of 7 presses detected, median latency 1 steps"
/// (kind "predicted_state"; "" otherwise).
std::string format_detector_score(const PolicyInputScore& score, int64_t episodes);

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
  PolicyInputScore policy_input;  // rollouts of `evaluate`
};

/// Validates the file (data/dataset.h validate_dataset; ipress::Error on any problem) and summarises it.
DatasetSummary summarize_dataset(const std::string& path);
/// Human-readable multi-line text of a summary.
std::string format_summary(const DatasetSummary& s);

}  // namespace ipress::data
