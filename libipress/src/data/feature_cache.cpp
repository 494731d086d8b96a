// Cached AST features per episode step (data/feature_cache.h).
#include "ipress/data/feature_cache.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"
#include "ipress/base/version.h"
#include "ipress/data/dataset.h"
#include "ipress/data/hdf5.h"

namespace ipress::data {

std::string file_content_hash(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(path + ": cannot open to hash");
  uint64_t h = 1469598103934665603ull;
  std::vector<char> buf(1 << 16);
  while (f) {
    f.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    const std::streamsize n = f.gcount();
    for (std::streamsize i = 0; i < n; ++i) {
      h ^= static_cast<uint8_t>(buf[static_cast<size_t>(i)]);
      h *= 1099511628211ull;
    }
  }
  char out[40];
  std::snprintf(out, sizeof out, "fnv1a64:%016llx", static_cast<unsigned long long>(h));
  return out;
}

bool feature_cache_valid(const std::string& out, const std::string& hash, const DatasetReader& reader) {
  if (!std::filesystem::exists(out) || !h5::File::is_hdf5(out)) return false;
  try {
    h5::File f = h5::File::open(out);
    if (!f.has_attr("kind") || f.attr_string("kind") != "ast_features") return false;
    if (f.attr_string("ast_hash") != hash) return false;
    if (f.attr_int("dataset_total") != reader.info().total) return false;
    if (f.attr_strings("dataset_episodes") != reader.episodes()) return false;
    // Caches before format 2 have no embedding_patch_max.
    if (!f.has_attr("format_version") || f.attr_int("format_version") < kFeatureCacheFormat) return false;
    // Every episode's arrays of the shapes the readers promise: (T,), (T, D), (T, C).
    const uint64_t dim = static_cast<uint64_t>(f.attr_int("embedding_dim"));
    const uint64_t classes = static_cast<uint64_t>(f.attr_int("num_classes"));
    const h5::Group data = f.open_group("data");
    for (const std::string& ep : reader.episodes()) {
      const uint64_t T = static_cast<uint64_t>(reader.meta(ep).num_samples);
      const h5::Group g = data.open_group(ep);
      if (g.open_dataset("predicted_state").shape() != std::vector<uint64_t>{T} ||
          g.open_dataset("embedding").shape() != std::vector<uint64_t>{T, dim} ||
          g.open_dataset("embedding_patch_max").shape() != std::vector<uint64_t>{T, dim} ||
          g.open_dataset("logits").shape() != std::vector<uint64_t>{T, classes})
        return false;
    }
    return true;
  } catch (const Error&) {
    return false;
  }
}

void write_feature_cache(const std::string& out, const DatasetReader& reader, const std::string& ast, const std::string& task,
                         double threshold, const data::WindowOutputs& wo) {
  const std::string& data_path = reader.path();
  if (wo.n != reader.info().total || static_cast<int64_t>(wo.embedding.size()) != wo.n * wo.dim ||
      static_cast<int64_t>(wo.patch_max.size()) != wo.n * wo.dim || static_cast<int64_t>(wo.logits.size()) != wo.n * wo.classes)
    throw Error(out + ": " + std::to_string(wo.n) + " feature rows for the " + std::to_string(reader.info().total) +
                " steps of " + data_path);
  const bool click = task == "click" && wo.classes == 1;
  AtomicOutput out_file(out, "write_feature_cache");
  {
    h5::File f = h5::File::create(out_file.tmp().string());
    f.set_attr("kind", "ast_features");
    f.set_attr("format_version", kFeatureCacheFormat);
    f.set_attr("ast_hash", file_content_hash(ast));
    f.set_attr("ast_path", ast);
    f.set_attr("ast_task", task);
    f.set_attr("dataset_path", data_path);
    f.set_attr("dataset_total", reader.info().total);
    f.set_attr("dataset_episodes", reader.episodes());
    f.set_attr("embedding_dim", wo.dim);
    f.set_attr("num_classes", wo.classes);
    f.set_attr("threshold", threshold);
    f.set_attr("ipress_version", version_string());
    h5::Group data = f.create_group("data");
    int64_t k0 = 0;
    for (const std::string& name : reader.episodes()) {
      const int64_t T = reader.meta(name).num_samples;
      h5::Group g = data.create_group(name);
      g.write_dataset<float>("embedding", wo.embedding.data() + k0 * wo.dim, {static_cast<uint64_t>(T), static_cast<uint64_t>(wo.dim)});
      g.write_dataset<float>("embedding_patch_max", wo.patch_max.data() + k0 * wo.dim,
                             {static_cast<uint64_t>(T), static_cast<uint64_t>(wo.dim)});
      g.write_dataset<float>("logits", wo.logits.data() + k0 * wo.classes, {static_cast<uint64_t>(T), static_cast<uint64_t>(wo.classes)});
      std::vector<uint8_t> state(static_cast<size_t>(T), 0);
      std::vector<int64_t> cls(static_cast<size_t>(T), 0);
      for (int64_t t = 0; t < T; ++t) {
        const float* l = wo.logits.data() + (k0 + t) * wo.classes;
        cls[static_cast<size_t>(t)] = std::max_element(l, l + wo.classes) - l;
        if (click) state[static_cast<size_t>(t)] = 1.0 / (1.0 + std::exp(-l[0])) >= threshold ? 1 : 0;
      }
      g.write_dataset<uint8_t>("predicted_state", state, {static_cast<uint64_t>(T)});
      g.write_dataset<int64_t>("predicted_class", cls, {static_cast<uint64_t>(T)});
      k0 += T;
    }
    f.close();
  }
  out_file.commit();
}

FeatureCache::FeatureCache(const std::string& path) : path_(path) {
  h5::File f = h5::File::open(path);
  if (!f.has_attr("kind") || f.attr_string("kind") != "ast_features")
    throw Error(path + ": not an ipress feature cache (no kind = ast_features; make one with `ipress features`)");
  ast_hash_ = f.attr_string("ast_hash");
  ast_task_ = f.attr_string("ast_task");
  dim_ = f.attr_int("embedding_dim");
  classes_ = f.attr_int("num_classes");
  episodes_ = f.attr_strings("dataset_episodes");
  format_ = f.has_attr("format_version") ? f.attr_int("format_version") : 1;
  // (AST widths are at most a few thousand; ast-base's is 768)
  if (dim_ < 1 || dim_ > (1 << 16) || classes_ < 1 || classes_ > (1 << 16))
    throw Error(path + ": embedding_dim " + std::to_string(dim_) + " and num_classes " + std::to_string(classes_) +
                " must be in [1, 65536]");
}

bool FeatureCache::matches(const std::string& ast_path) const { return file_content_hash(ast_path) == ast_hash_; }

namespace {

std::string shape_text(const std::vector<uint64_t>& s) {
  std::string t = "(";
  for (size_t i = 0; i < s.size(); ++i) t += (i ? ", " : "") + std::to_string(s[i]);
  return t + (s.size() == 1 ? ",)" : ")");
}

// An episode's array, checked before it is read to be (T,) (width 0) or (T, width), T being the
// episode's step count (the length of its predicted_state).
template <typename T>
std::vector<T> read_ep(const std::string& path, const std::vector<std::string>& eps, const std::string& ep, const char* what,
                       int64_t width) {
  if (std::find(eps.begin(), eps.end(), ep) == eps.end()) throw Error(path + ": no episode '" + ep + "' in the feature cache");
  h5::File f = h5::File::open(path);
  const h5::Group g = f.open_group("data").open_group(ep);
  const std::vector<uint64_t> steps = g.open_dataset("predicted_state").shape();
  if (steps.size() != 1)
    throw Error(path + ": /data/" + ep + "/predicted_state: shape " + shape_text(steps) + ", expected (T,)");
  const h5::Dataset d = g.open_dataset(what);
  const std::vector<uint64_t> s = d.shape();
  const bool ok = width == 0 ? s.size() == 1 && s[0] == steps[0]
                             : s.size() == 2 && s[0] == steps[0] && s[1] == static_cast<uint64_t>(width);
  if (!ok)
    throw Error(path + ": /data/" + ep + "/" + what + ": shape " + shape_text(s) + ", expected (" +
                std::to_string(steps[0]) + (width == 0 ? ",)" : ", " + std::to_string(width) + ")"));
  return d.template read<T>();
}

}  // namespace

std::vector<float> FeatureCache::embedding(const std::string& ep, nn::AstPooling pooling) const {
  if (pooling == nn::AstPooling::Cls) return read_ep<float>(path_, episodes_, ep, "embedding", dim_);
  if (format_ < 2)
    throw Error(path_ + ": a feature cache of format " + std::to_string(format_) + ", without the " +
                nn::ast_pooling_name(pooling) + " embedding; rebuild it with `ipress features --force`");
  return read_ep<float>(path_, episodes_, ep, "embedding_patch_max", dim_);
}
std::vector<float> FeatureCache::logits(const std::string& ep) const {
  return read_ep<float>(path_, episodes_, ep, "logits", classes_);
}
std::vector<uint8_t> FeatureCache::predicted_state(const std::string& ep) const {
  return read_ep<uint8_t>(path_, episodes_, ep, "predicted_state", 0);
}
int64_t FeatureCache::num_steps(const std::string& ep) const {
  return static_cast<int64_t>(read_ep<uint8_t>(path_, episodes_, ep, "predicted_state", 0).size());
}

}  // namespace ipress::data
