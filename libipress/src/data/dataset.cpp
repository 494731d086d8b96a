#include "ipress/data/dataset.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/base/version.h"

namespace ipress::data {
namespace {

// Index of "demo_12" -> 12; -1 if the name does not have the form <prefix>_<digits>.
int64_t episode_index(const std::string& name, const std::string& prefix) {
  if (name.size() <= prefix.size() + 1 || name.compare(0, prefix.size(), prefix) != 0 || name[prefix.size()] != '_')
    return -1;
  int64_t v = 0;
  for (size_t i = prefix.size() + 1; i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9') return -1;
    v = v * 10 + (name[i] - '0');
  }
  return v;
}

template <typename T, size_t N>
std::vector<T> flatten(const std::vector<std::array<T, N>>& v) {
  std::vector<T> out;
  out.reserve(v.size() * N);
  for (const auto& a : v) out.insert(out.end(), a.begin(), a.end());
  return out;
}
template <typename T, size_t N>
std::vector<std::array<T, N>> unflatten(const std::vector<T>& v) {
  std::vector<std::array<T, N>> out(v.size() / N);
  for (size_t i = 0; i < out.size(); ++i) std::copy_n(v.begin() + i * N, N, out[i].begin());
  return out;
}

}  // namespace

std::string kind_name(EpisodeKind k) { return k == EpisodeKind::Demos ? "demos" : "rollouts"; }
std::string episode_prefix(EpisodeKind k) { return k == EpisodeKind::Demos ? "demo" : "rollout"; }
std::string episode_name(EpisodeKind k, int64_t index) { return episode_prefix(k) + "_" + std::to_string(index); }

// ---- writing -----------------------------------------------------------------------------------
h5::Group write_episode(h5::Group& parent, const std::string& name, const data::EpisodeRecord& r,
                        const StorageOptions& storage) {
  const std::string where = parent.file_name() + ": " + name;
  const uint64_t T = r.actions.size();
  const uint64_t H = static_cast<uint64_t>(std::max(0, r.image_height));
  const uint64_t W = static_cast<uint64_t>(std::max(0, r.image_width));
  if (T == 0) throw Error(where + ": episode has no steps");
  if (H == 0 || W == 0) throw Error(where + ": image size must be positive");
  if (r.button_state.size() != T || r.eef_pos.size() != T || r.wrist_rgb.size() != T * H * W * 3)
    throw Error(where + ": inconsistent episode record (T=" + std::to_string(T) + " actions, " +
                std::to_string(r.button_state.size()) + " button states, " + std::to_string(r.eef_pos.size()) +
                " positions, " + std::to_string(r.wrist_rgb.size()) + " image bytes for " + std::to_string(H) + "x" +
                std::to_string(W) + ")");
  if (!r.button_contact.empty() && r.button_contact.size() != T)
    throw Error(where + ": " + std::to_string(r.button_contact.size()) + " button contact samples for T=" +
                std::to_string(T));
  if (r.policy_input_dim < 0 || r.policy_input.size() != T * static_cast<uint64_t>(r.policy_input_dim) ||
      (r.policy_input_dim > 0 && r.policy_input_kind.empty()))
    throw Error(where + ": inconsistent policy input (" + std::to_string(r.policy_input.size()) + " values for T=" +
                std::to_string(T) + " x " + std::to_string(r.policy_input_dim) + ", kind '" + r.policy_input_kind + "')");
  if (r.mic_preroll_samples < 0 || static_cast<uint64_t>(r.mic_preroll_samples) > r.mic.size())
    throw Error(where + ": mic pre-roll longer than the mic stream");

  h5::Group g = parent.create_group(name);
  g.set_attr("num_samples", static_cast<int64_t>(T));
  g.set_attr("seed", r.seed);
  g.set_attr("success", r.success);
  g.set_attr("pressed", r.pressed);
  g.set_attr("retracted", r.retracted);
  g.set_attr("protective_stop", r.protective_stop);
  g.set_attr("timeout", r.timeout);
  g.set_attr("press_step", static_cast<int64_t>(r.press_step));
  g.set_attr("peak_fz", r.peak_fz_n);
  g.set_attr("button_type", r.button_type);
  g.set_attr("control_rate_hz", r.control_rate_hz);

  g.write_dataset("actions", flatten(r.actions), {T, 3});
  std::vector<float> rewards(T, 0.0f);
  std::vector<uint8_t> dones(T, 0);
  if (r.success) rewards[T - 1] = 1.0f;
  dones[T - 1] = 1;
  g.write_dataset("rewards", rewards, {T});
  g.write_dataset("dones", dones, {T});
  g.write_dataset("obs/wrist_rgb", r.wrist_rgb, {T, H, W, 3},
                  h5::DatasetOptions{{1, H, W, 3}, storage.image_gzip_level, false});
  g.write_dataset("obs/button_state", r.button_state, {T});
  if (!r.button_contact.empty()) g.write_dataset("obs/button_contact", r.button_contact, {T});
  g.write_dataset("obs/eef_pos", flatten(r.eef_pos), {T, 3});
  if (r.policy_input_dim > 0)
    g.write_dataset("obs/policy_input", r.policy_input, {T, static_cast<uint64_t>(r.policy_input_dim)})
        .set_attr("kind", r.policy_input_kind);
  const uint64_t S = r.mic.size();
  h5::Dataset mic = g.write_dataset("audio/mic", r.mic, {S}, h5::DatasetOptions{{48000}, storage.stream_gzip_level, true});
  mic.set_attr("rate_hz", r.mic_rate_hz);
  mic.set_attr("preroll_samples", r.mic_preroll_samples);
  const uint64_t S_ft = r.wrench.size();
  h5::Dataset ft = g.write_dataset("ft/wrench", flatten(r.wrench), {S_ft, 6},
                                   h5::DatasetOptions{{1000, 6}, storage.stream_gzip_level, true});
  ft.set_attr("rate_hz", r.ft_rate_hz);
  return g;
}

data::EpisodeRecord read_episode(const h5::Group& parent, const std::string& name) {
  const h5::Group g = parent.open_group(name);
  data::EpisodeRecord r;
  r.seed = g.attr_uint("seed");
  r.button_type = g.attr_string("button_type");
  r.control_rate_hz = g.attr_double("control_rate_hz");
  r.success = g.attr_bool("success");
  r.pressed = g.attr_bool("pressed");
  r.retracted = g.attr_bool("retracted");
  r.protective_stop = g.attr_bool("protective_stop");
  r.timeout = g.attr_bool("timeout");
  r.press_step = static_cast<int>(g.attr_int("press_step"));
  r.peak_fz_n = g.attr_double("peak_fz");
  r.actions = unflatten<float, 3>(g.open_dataset("actions").read<float>());
  const h5::Dataset img = g.open_dataset("obs/wrist_rgb");
  const auto shape = img.shape();
  if (shape.size() != 4) throw Error(img.file_name() + ": " + img.path() + ": expected (T,H,W,3)");
  r.image_height = static_cast<int>(shape[1]);
  r.image_width = static_cast<int>(shape[2]);
  r.wrist_rgb = img.read<uint8_t>();
  r.button_state = g.open_dataset("obs/button_state").read<uint8_t>();
  if (g.is_dataset("obs/button_contact")) r.button_contact = g.open_dataset("obs/button_contact").read<uint8_t>();
  r.eef_pos = unflatten<float, 3>(g.open_dataset("obs/eef_pos").read<float>());
  if (g.is_dataset("obs/policy_input")) {
    const h5::Dataset in = g.open_dataset("obs/policy_input");
    r.policy_input = in.read<float>();
    r.policy_input_dim = static_cast<int64_t>(in.shape().at(1));
    r.policy_input_kind = in.attr_string("kind");
  }
  const h5::Dataset mic = g.open_dataset("audio/mic");
  r.mic = mic.read<float>();
  r.mic_rate_hz = mic.attr_double("rate_hz");
  r.mic_preroll_samples = mic.attr_int("preroll_samples");
  const h5::Dataset ft = g.open_dataset("ft/wrench");
  r.wrench = unflatten<float, 6>(ft.read<float>());
  r.ft_rate_hz = ft.attr_double("rate_hz");
  return r;
}

void finish_dataset(h5::File& file, const DatasetInfo& info, const std::vector<std::string>& train,
                    const std::vector<std::string>& valid) {
  h5::Group data = file.require_group("data");
  const std::string prefix = episode_prefix(info.kind);
  int64_t total = 0, n = 0;
  for (const std::string& name : data.children()) {
    if (episode_index(name, prefix) < 0) continue;
    total += data.open_group(name).attr_int("num_samples");
    ++n;
  }
  data.set_attr("kind", kind_name(info.kind));
  data.set_attr("schema_version", static_cast<int64_t>(kSchemaVersion));
  data.set_attr("ipress_version", info.ipress_version.empty() ? version_string() : info.ipress_version);
  data.set_attr("env", info.env_json);
  // robomimic reads env_args (JSON: env_name, type, env_kwargs)
  nlohmann::json env_args;
  env_args["env_name"] = "ipress_button_press";
  env_args["type"] = 0;
  try {
    env_args["env_kwargs"] = nlohmann::json::parse(info.env_json);
  } catch (const nlohmann::json::exception& e) {
    throw Error(file.file_name() + ": /data: env is not valid JSON: " + e.what());
  }
  data.set_attr("env_args", env_args.dump());
  data.set_attr("control_rate_hz", info.control_rate_hz);
  data.set_attr("mic_rate_hz", info.mic_rate_hz);
  data.set_attr("ft_rate_hz", info.ft_rate_hz);
  data.set_attr("total", total);
  data.set_attr("num_episodes", n);
  file.write_strings("mask/train", train);
  file.write_strings("mask/valid", valid);
}

void split_train_valid(const std::vector<std::string>& names, double valid_fraction, uint64_t seed,
                       std::vector<std::string>& train, std::vector<std::string>& valid) {
  if (!(valid_fraction >= 0.0 && valid_fraction < 1.0))
    throw Error("valid fraction must be in [0, 1), got " + std::to_string(valid_fraction));
  const size_t n = names.size();
  size_t n_valid = static_cast<size_t>(std::llround(valid_fraction * static_cast<double>(n)));
  if (valid_fraction > 0 && n >= 2) n_valid = std::max<size_t>(n_valid, 1);
  n_valid = std::min(n_valid, n > 0 ? n - 1 : 0);
  // partial Fisher-Yates: the first n_valid of a seeded permutation go to valid
  std::vector<size_t> perm(n);
  for (size_t i = 0; i < n; ++i) perm[i] = i;
  Generator g = Generator::derive(seed, 0x5A11D);
  for (size_t i = 0; i < n_valid; ++i) std::swap(perm[i], perm[i + g.uniform_int(n - i)]);
  std::vector<bool> is_valid(n, false);
  for (size_t i = 0; i < n_valid; ++i) is_valid[perm[i]] = true;
  train.clear();
  valid.clear();
  for (size_t i = 0; i < n; ++i) (is_valid[i] ? valid : train).push_back(names[i]);
}

void write_dataset_file(const std::string& path, const DatasetInfo& info,
                        const std::vector<data::EpisodeRecord>& episodes, double valid_fraction, uint64_t split_seed,
                        bool overwrite) {
  std::error_code ec;
  if (std::filesystem::exists(path, ec) && !overwrite)
    throw Error(path + ": already exists (pass --overwrite to replace it)");
  AtomicOutput out(path, "write_dataset_file");
  {
    h5::File f = h5::File::create(out.tmp().string());
    h5::Group data = f.create_group("data");
    std::vector<std::string> names;
    for (size_t i = 0; i < episodes.size(); ++i) {
      names.push_back(episode_name(info.kind, static_cast<int64_t>(i)));
      write_episode(data, names.back(), episodes[i]);
    }
    std::vector<std::string> train, valid;
    split_train_valid(names, valid_fraction, split_seed, train, valid);
    finish_dataset(f, info, train, valid);
    f.close();
  }
  out.commit();
}

// ---- reading -----------------------------------------------------------------------------------
DatasetReader::DatasetReader(const std::string& path) : path_(path), file_(h5::File::open(path)) {
  if (!file_.is_group("data") || !file_.open_group("data").has_attr("schema_version") ||
      !file_.open_group("data").has_attr("kind"))
    throw Error(path + ": not an ipress dataset (no /data group with kind and schema_version attributes; "
                       "ipress files are written by `ipress collect` and `ipress evaluate`)");
  const h5::Group data = file_.open_group("data");
  info_.schema_version = static_cast<int>(data.attr_int("schema_version"));
  if (info_.schema_version != kSchemaVersion)
    throw Error(path + ": schema version " + std::to_string(info_.schema_version) + ", this ipress reads version " +
                std::to_string(kSchemaVersion) + " (re-create the file with this version of ipress)");
  const std::string kind = data.attr_string("kind");
  if (kind == "demos")
    info_.kind = EpisodeKind::Demos;
  else if (kind == "rollouts")
    info_.kind = EpisodeKind::Rollouts;
  else
    throw Error(path + ": /data: unknown kind '" + kind + "' (expected demos or rollouts)");
  for (const char* a : {"ipress_version", "env", "control_rate_hz", "mic_rate_hz", "ft_rate_hz", "total", "num_episodes"})
    if (!data.has_attr(a)) throw Error(path + ": /data: attribute '" + a + "' missing (incomplete file?)");
  info_.ipress_version = data.attr_string("ipress_version");
  info_.env_json = data.attr_string("env");
  info_.control_rate_hz = data.attr_double("control_rate_hz");
  info_.mic_rate_hz = data.attr_double("mic_rate_hz");
  info_.ft_rate_hz = data.attr_double("ft_rate_hz");
  info_.total = data.attr_int("total");
  info_.num_episodes = data.attr_int("num_episodes");
  const std::string prefix = episode_prefix(info_.kind);
  std::vector<std::pair<int64_t, std::string>> found;
  for (const std::string& name : data.children()) {
    const int64_t i = episode_index(name, prefix);
    if (i >= 0) found.emplace_back(i, name);
  }
  std::sort(found.begin(), found.end());
  for (auto& f : found) episodes_.push_back(f.second);
}

h5::Group DatasetReader::episode_group(const std::string& name) const { return file_.open_group("data/" + name); }

EpisodeMeta DatasetReader::meta(const std::string& name) const {
  const h5::Group g = episode_group(name);
  EpisodeMeta m;
  m.name = name;
  m.num_samples = g.attr_int("num_samples");
  m.seed = g.attr_uint("seed");
  m.success = g.attr_bool("success");
  m.pressed = g.attr_bool("pressed");
  m.retracted = g.attr_bool("retracted");
  m.protective_stop = g.attr_bool("protective_stop");
  m.timeout = g.attr_bool("timeout");
  m.press_step = g.attr_int("press_step");
  m.peak_fz_n = g.attr_double("peak_fz");
  m.button_type = g.attr_string("button_type");
  const auto img = g.open_dataset("obs/wrist_rgb").shape();
  if (img.size() == 4) m.image_height = static_cast<int64_t>(img[1]), m.image_width = static_cast<int64_t>(img[2]);
  const h5::Dataset mic = g.open_dataset("audio/mic");
  m.mic_samples = static_cast<int64_t>(mic.num_elements());
  m.mic_preroll_samples = mic.attr_int("preroll_samples");
  return m;
}

data::EpisodeRecord DatasetReader::load(const std::string& name) const {
  h5::Group data = file_.open_group("data");
  return read_episode(data, name);
}

std::vector<uint8_t> DatasetReader::frames(const std::string& name, int64_t t, int64_t count) const {
  if (t < 0 || count < 0) throw Error(path_ + ": " + name + ": negative frame range");
  return episode_group(name).open_dataset("obs/wrist_rgb").read_rows<uint8_t>(static_cast<uint64_t>(t),
                                                                               static_cast<uint64_t>(count));
}

std::vector<std::string> DatasetReader::mask(const std::string& split) const {
  if (!file_.is_dataset("mask/" + split)) return {};
  return file_.open_dataset("mask/" + split).read_strings();
}

// ---- validation --------------------------------------------------------------------------------
namespace {

void expect(bool ok, const h5::Dataset& d, const std::string& problem) {
  if (!ok) throw Error(d.file_name() + ": " + d.path() + ": " + problem);
}

std::string shape_str(const std::vector<uint64_t>& s) {
  std::string out = "(";
  for (size_t i = 0; i < s.size(); ++i) out += (i ? "," : "") + std::to_string(s[i]);
  return out + (s.size() == 1 ? ",)" : ")");
}

h5::Dataset check_dataset(const h5::Group& g, const std::string& name, h5::DType dtype,
                          const std::vector<int64_t>& shape /* -1 = any */) {
  if (!g.is_dataset(name)) throw Error(g.file_name() + ": " + g.path() + "/" + name + ": dataset missing");
  h5::Dataset d = g.open_dataset(name);
  expect(d.dtype() == dtype, d, "dtype " + h5::dtype_name(d.dtype()) + ", expected " + h5::dtype_name(dtype));
  const auto s = d.shape();
  bool ok = s.size() == shape.size();
  for (size_t i = 0; ok && i < s.size(); ++i) ok = shape[i] < 0 || static_cast<int64_t>(s[i]) == shape[i];
  if (!ok) {
    std::string want = "(";
    for (size_t i = 0; i < shape.size(); ++i) want += (i ? "," : "") + (shape[i] < 0 ? std::string("*") : std::to_string(shape[i]));
    want += shape.size() == 1 ? ",)" : ")";
    expect(false, d, "shape " + shape_str(s) + ", expected " + want);
  }
  return d;
}

void check_finite(const h5::Dataset& d) {
  // read in blocks of rows so that long streams do not need one big buffer
  const auto s = d.shape();
  const uint64_t rows = s.empty() ? 1 : s[0];
  uint64_t row_elems = 1;
  for (size_t i = 1; i < s.size(); ++i) row_elems *= s[i];
  const uint64_t block = 1 << 16;
  for (uint64_t r = 0; r < rows; r += block) {
    const auto v = s.empty() ? d.read<float>() : d.read_rows<float>(r, std::min(block, rows - r));
    for (size_t i = 0; i < v.size(); ++i)
      if (!std::isfinite(v[i]))
        expect(false, d, std::string(std::isnan(v[i]) ? "NaN" : "inf") + " at element " + std::to_string(r * row_elems + i));
  }
}

}  // namespace

std::optional<h5::Dataset> checked_policy_input(const h5::Group& g) {
  if (!g.is_dataset("obs/policy_input")) return std::nullopt;
  h5::Dataset in = check_dataset(g, "obs/policy_input", h5::DType::F32, {g.attr_int("num_samples"), -1});
  const int64_t dim = static_cast<int64_t>(in.shape()[1]);
  expect(dim > 0, in, "no values per step");
  expect(in.has_attr("kind"), in, "attribute 'kind' missing");
  const std::string kind = in.attr_string("kind");
  expect(kind == "button_state" || kind == "predicted_state" || kind == "logits" || kind == "embedding", in,
         "unknown kind '" + kind + "' (known: button_state, predicted_state, logits, embedding)");
  expect(dim == 1 || (kind != "button_state" && kind != "predicted_state"), in,
         "kind '" + kind + "' has one value per step, not " + std::to_string(dim));
  return std::optional<h5::Dataset>(std::move(in));
}

void validate_dataset(const std::string& path) {
  DatasetReader reader(path);  // HDF5 + ipress + schema version + /data attrs
  const h5::Group data = reader.file().open_group("data");
  // env (the cell's configuration): a JSON object, which the report compares between files.
  if (const nlohmann::json env = nlohmann::json::parse(reader.info().env_json, nullptr, /*allow_exceptions=*/false);
      !env.is_object())
    throw Error(path + ": /data: attribute 'env' is not a JSON object (the cell's configuration)");
  int64_t total = 0;
  for (const std::string& name : reader.episodes()) {
    const h5::Group g = reader.episode_group(name);
    for (const char* a : {"num_samples", "seed", "success", "pressed", "retracted", "protective_stop", "timeout",
                          "press_step", "peak_fz", "button_type", "control_rate_hz"})
      if (!g.has_attr(a)) throw Error(path + ": " + g.path() + ": attribute '" + a + "' missing");
    const int64_t T = g.attr_int("num_samples");
    if (T <= 0) throw Error(path + ": " + g.path() + ": num_samples must be > 0, got " + std::to_string(T));
    total += T;
    check_finite(check_dataset(g, "actions", h5::DType::F32, {T, 3}));
    check_finite(check_dataset(g, "rewards", h5::DType::F32, {T}));
    check_dataset(g, "dones", h5::DType::U8, {T});
    const h5::Dataset img = check_dataset(g, "obs/wrist_rgb", h5::DType::U8, {T, -1, -1, 3});
    expect(img.shape()[1] > 0 && img.shape()[2] > 0, img, "empty image size");
    check_dataset(g, "obs/button_state", h5::DType::U8, {T});
    if (g.is_dataset("obs/button_contact")) check_dataset(g, "obs/button_contact", h5::DType::U8, {T});
    check_finite(check_dataset(g, "obs/eef_pos", h5::DType::F32, {T, 3}));
    if (const auto in = checked_policy_input(g)) check_finite(*in);
    const h5::Dataset mic = check_dataset(g, "audio/mic", h5::DType::F32, {-1});
    for (const char* a : {"rate_hz", "preroll_samples"})
      if (!mic.has_attr(a)) expect(false, mic, std::string("attribute '") + a + "' missing");
    const int64_t pre = mic.attr_int("preroll_samples");
    expect(pre >= 0 && pre <= static_cast<int64_t>(mic.num_elements()), mic, "preroll_samples outside the stream");
    expect(mic.attr_double("rate_hz") > 0, mic, "rate_hz must be > 0");
    check_finite(mic);
    const h5::Dataset ft = check_dataset(g, "ft/wrench", h5::DType::F32, {-1, 6});
    if (!ft.has_attr("rate_hz")) expect(false, ft, "attribute 'rate_hz' missing");
    check_finite(ft);
  }
  if (total != reader.info().total)
    throw Error(path + ": /data: total = " + std::to_string(reader.info().total) + " but the episodes hold " +
                std::to_string(total) + " steps");
  if (static_cast<int64_t>(reader.episodes().size()) != reader.info().num_episodes)
    throw Error(path + ": /data: num_episodes = " + std::to_string(reader.info().num_episodes) + " but " +
                std::to_string(reader.episodes().size()) + " episode groups are present");
  std::vector<std::string> seen;
  for (const char* split : {"train", "valid"}) {
    if (!reader.file().is_dataset(std::string("mask/") + split))
      throw Error(path + ": /mask/" + split + ": dataset missing");
    for (const std::string& name : reader.mask(split)) {
      if (std::find(reader.episodes().begin(), reader.episodes().end(), name) == reader.episodes().end())
        throw Error(path + ": /mask/" + split + ": names '" + name + "', which is not an episode of the file");
      if (std::find(seen.begin(), seen.end(), name) != seen.end())
        throw Error(path + ": /mask/" + split + ": '" + name + "' is listed twice (or in both train and valid)");
      seen.push_back(name);
    }
  }
  (void)data;
}

}  // namespace ipress::data
