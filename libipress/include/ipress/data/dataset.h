#pragma once
// The ipress episode file (robomimic-compatible HDF5; the field-by-field text is datasets/SCHEMA.md):
//   /data                 attrs kind ("demos" | "rollouts"), schema_version, ipress_version, env,
//                         env_args, control_rate_hz, mic_rate_hz, ft_rate_hz, total, num_episodes
//   /data/<prefix>_<i>    prefix "demo" or "rollout"; attrs num_samples, seed, success, ... ; datasets
//                         actions, rewards, dones, obs/{wrist_rgb,button_state,eef_pos}, audio/mic,
//                         ft/wrench
//   /mask/train, /mask/valid   episode names (fixed-length strings)
// One writer and one reader serve demonstrations (collect) and rollouts (evaluate).
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ipress/data/episode.h"
#include "ipress/data/hdf5.h"

namespace ipress::data {

constexpr int kSchemaVersion = 1;

enum class EpisodeKind { Demos, Rollouts };
std::string kind_name(EpisodeKind k);      // "demos" / "rollouts"
std::string episode_prefix(EpisodeKind k);  // "demo" / "rollout"
std::string episode_name(EpisodeKind k, int64_t index);  // "demo_3"

/// How images and streams are compressed (images: one frame per chunk).
struct StorageOptions {
  int image_gzip_level = 4;
  int stream_gzip_level = 1;  // audio/mic and ft/wrench (with shuffle)
};

/// Writes one episode as group `name` under parent (datasets + per-episode attrs). Returns the group
/// so that callers can add attributes (evaluate's rollout summaries). Throws ipress::Error if the
/// record's arrays are inconsistent (sizes vs T, H, W) or the group exists.
h5::Group write_episode(h5::Group& parent, const std::string& name, const data::EpisodeRecord& record,
                        const StorageOptions& storage = {});
/// Reads a whole episode back (the inverse of write_episode).
data::EpisodeRecord read_episode(const h5::Group& parent, const std::string& name);

/// File-level metadata (the /data attributes).
struct DatasetInfo {
  EpisodeKind kind = EpisodeKind::Demos;
  int schema_version = kSchemaVersion;
  std::string ipress_version;
  std::string env_json = "{}";  // all cell parameters (sim::cell_config_json)
  double control_rate_hz = 10, mic_rate_hz = 48000, ft_rate_hz = 1000;
  int64_t total = 0;            // sum of num_samples
  int64_t num_episodes = 0;
};

/// Writes /data attributes (total and num_episodes are computed from the episodes present) and the
/// masks. Episode groups must already be under /data.
void finish_dataset(h5::File& file, const DatasetInfo& info, const std::vector<std::string>& train,
                    const std::vector<std::string>& valid);

/// Deterministic per-episode split: round(valid_fraction * n) episodes, chosen with Generator(seed),
/// go to valid (at least one when 0 < fraction and n >= 2), the rest to train; both in index order.
void split_train_valid(const std::vector<std::string>& names, double valid_fraction, uint64_t seed,
                       std::vector<std::string>& train, std::vector<std::string>& valid);

/// A whole file in one go (e.g. evaluate's rollouts): episodes as <prefix>_0, _1, ... in order, the
/// /data attributes and the masks (split_train_valid with valid_fraction and split_seed), written to
/// "<path>.tmp" and renamed when complete. Throws ipress::Error if path exists and !overwrite, or
/// if it cannot be written (the temporary file is removed).
void write_dataset_file(const std::string& path, const DatasetInfo& info,
                        const std::vector<data::EpisodeRecord>& episodes, double valid_fraction = 0.0,
                        uint64_t split_seed = 0, bool overwrite = false);

/// The attributes of one episode, without loading its arrays.
struct EpisodeMeta {
  std::string name;
  int64_t num_samples = 0;
  uint64_t seed = 0;
  bool success = false, pressed = false, retracted = false, protective_stop = false, timeout = false;
  int64_t press_step = -1;
  double peak_fz_n = 0;
  std::string button_type;
  int64_t image_height = 0, image_width = 0;
  int64_t mic_samples = 0, mic_preroll_samples = 0;
};

/// Reads an ipress episode file. The constructor checks that it is an HDF5 file of ipress with this
/// schema version (ipress::Error otherwise: "not an HDF5 file", "not an ipress dataset", "schema
/// version N, expected 1 ..."); episodes load lazily.
class DatasetReader {
 public:
  explicit DatasetReader(const std::string& path);
  const std::string& path() const { return path_; }
  const DatasetInfo& info() const { return info_; }
  /// Episode names in index order (demo_0, demo_1, ..., demo_10).
  const std::vector<std::string>& episodes() const { return episodes_; }
  EpisodeMeta meta(const std::string& name) const;
  data::EpisodeRecord load(const std::string& name) const;
  /// Frames [t, t + count) of obs/wrist_rgb, (count,H,W,3).
  std::vector<uint8_t> frames(const std::string& name, int64_t t, int64_t count) const;
  /// /mask/<split> ("train" or "valid"); empty if the file has no such mask.
  std::vector<std::string> mask(const std::string& split) const;
  /// Low-level access for other readers (sequence samplers, feature caches).
  h5::Group episode_group(const std::string& name) const;
  const h5::File& file() const { return file_; }

 private:
  std::string path_;
  h5::File file_;
  DatasetInfo info_;
  std::vector<std::string> episodes_;
};

/// Full schema check (what `inspect` runs and what every later stage may run on its inputs):
/// file-level attributes, every episode's datasets (presence, dtype, shape consistent with
/// num_samples, H, W), attrs, float datasets free of NaN/inf, masks naming existing episodes without
/// overlap. Throws ipress::Error naming the file and the first offending object.
void validate_dataset(const std::string& path);

/// The kinds of obs/policy_input (SCHEMA.md) and their check: (num_samples, D) float32 with a known
/// `kind` attribute, D = 1 for the two states. Returns the dataset, or std::nullopt when the episode
/// has none; ipress::Error naming the file and the dataset otherwise. validate_dataset runs it.
std::optional<h5::Dataset> checked_policy_input(const h5::Group& episode);

}  // namespace ipress::data
