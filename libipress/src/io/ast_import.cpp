#include "ipress/io/ast_import.h"

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <vector>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/io/checkpoint.h"

namespace ipress::io {
namespace {

constexpr const char* kPosName = "audio_spectrogram_transformer.embeddings.position_embeddings";
constexpr const char* kHeadWeight = "classifier.dense.weight";

/// grid (D, F, T) row-major -> (D, F, t) adapted along time.
std::vector<float> adapt_time(const std::vector<float>& g, int64_t D, int64_t F, int64_t T, int64_t t) {
  std::vector<float> out(size_t(D * F * t));
  if (t <= T) {
    const int64_t start = T / 2 - t / 2;
    for (int64_t r = 0; r < D * F; ++r)
      for (int64_t j = 0; j < t; ++j) out[size_t(r * t + j)] = g[size_t(r * T + start + j)];
    return out;
  }
  // PyTorch upsample (align_corners=False): src = scale * (dst + 0.5) - 0.5, clamped at 0.
  const float scale = float(T) / float(t);
  std::vector<int64_t> i0(static_cast<size_t>(t)), i1(static_cast<size_t>(t));
  std::vector<float> l1(static_cast<size_t>(t));
  for (int64_t j = 0; j < t; ++j) {
    float src = scale * (float(j) + 0.5f) - 0.5f;
    if (src < 0.f) src = 0.f;
    const int64_t a = int64_t(src);
    i0[size_t(j)] = a;
    i1[size_t(j)] = a < T - 1 ? a + 1 : a;
    l1[size_t(j)] = src - float(a);
  }
  for (int64_t r = 0; r < D * F; ++r)
    for (int64_t j = 0; j < t; ++j) {
      const float* row = g.data() + r * T;
      const float w1 = l1[size_t(j)], w0 = 1.f - w1;
      out[size_t(r * t + j)] = w0 * row[i0[size_t(j)]] + w1 * row[i1[size_t(j)]];
    }
  return out;
}

/// grid (D, F, T) -> (D, f, T) adapted along frequency (same rule).
std::vector<float> adapt_freq(const std::vector<float>& g, int64_t D, int64_t F, int64_t T, int64_t f) {
  std::vector<float> out(size_t(D * f * T));
  if (f <= F) {
    const int64_t start = F / 2 - f / 2;
    for (int64_t d = 0; d < D; ++d)
      for (int64_t i = 0; i < f; ++i)
        for (int64_t j = 0; j < T; ++j) out[size_t((d * f + i) * T + j)] = g[size_t((d * F + start + i) * T + j)];
    return out;
  }
  const float scale = float(F) / float(f);
  for (int64_t i = 0; i < f; ++i) {
    float src = scale * (float(i) + 0.5f) - 0.5f;
    if (src < 0.f) src = 0.f;
    const int64_t a = int64_t(src), b = a < F - 1 ? a + 1 : a;
    const float w1 = src - float(a), w0 = 1.f - w1;
    for (int64_t d = 0; d < D; ++d)
      for (int64_t j = 0; j < T; ++j)
        out[size_t((d * f + i) * T + j)] = w0 * g[size_t((d * F + a) * T + j)] + w1 * g[size_t((d * F + b) * T + j)];
  }
  return out;
}

int64_t grid_extent(int64_t input, int64_t patch, int64_t stride) { return (input - patch) / stride + 1; }

struct SourceGrid {
  int64_t frames = 0, mel_bins = 0, fstride = 0, tstride = 0;
};

/// HF config.json fields that fix the position-embedding grid (0 where absent).
SourceGrid read_hf_config(const std::string& path) {
  SourceGrid g;
  std::ifstream in(path);
  if (!in) return g;
  nlohmann::json j;
  try {
    in >> j;
  } catch (const std::exception& e) {
    throw Error("load_hf_ast: " + path + " is not valid JSON: " + e.what());
  }
  auto get = [&](const char* key) -> int64_t {
    return j.contains(key) && j[key].is_number_integer() ? j[key].get<int64_t>() : 0;
  };
  g.frames = get("max_length");
  g.mel_bins = get("num_mel_bins");
  g.fstride = get("frequency_stride");
  g.tstride = get("time_stride");
  return g;
}

AstImportReport load_impl(nn::AST& model, const SafetensorsFile& file, const AstImportOptions& o,
                          const SourceGrid& from_json) {
  const nn::AstConfig& c = model.config();
  const std::string src = file.source;
  nn::NamedTensors given = named_tensors(file);

  // ASTModel checkpoints carry no prefix.
  bool has_prefix = false;
  for (const auto& kv : given)
    if (kv.first.rfind(nn::kAstPrefix, 0) == 0) has_prefix = true;
  if (!has_prefix)
    for (auto& kv : given)
      if (kv.first.rfind("classifier.", 0) != 0) kv.first = nn::kAstPrefix + kv.first;

  std::map<std::string, size_t> index;
  for (size_t i = 0; i < given.size(); ++i) index[given[i].first] = i;

  AstImportReport report;
  // ---- position embeddings --------------------------------------------------------------
  auto pos_it = index.find(kPosName);
  if (pos_it == index.end()) throw Error("load_hf_ast: " + src + ": no tensor '" + kPosName + "'");
  Tensor& pos = given[pos_it->second].second;
  if (pos.ndim() != 3 || pos.dim(0) != 1 || pos.dim(2) != c.hidden_size || pos.dim(1) < 3)
    throw Error("load_hf_ast: " + src + ": " + kPosName + " has shape " + shape_str(pos) + ", expected (1, N, " +
                std::to_string(c.hidden_size) + ")");
  const int64_t n0 = pos.dim(1) - 2;
  SourceGrid g;
  if (o.source_frames > 0) {
    g.frames = o.source_frames;
    g.mel_bins = o.source_mel_bins;
    g.fstride = o.source_fstride;
    g.tstride = o.source_tstride;
  } else if (from_json.frames > 0) {
    g = from_json;
    if (o.source_mel_bins > 0) g.mel_bins = o.source_mel_bins;
    if (o.source_fstride > 0) g.fstride = o.source_fstride;
    if (o.source_tstride > 0) g.tstride = o.source_tstride;
  }
  int64_t f0, t0;
  if (g.frames > 0) {
    const int64_t mel = g.mel_bins > 0 ? g.mel_bins : c.num_mel_bins;
    const int64_t fs = g.fstride > 0 ? g.fstride : c.fstride, ts = g.tstride > 0 ? g.tstride : c.tstride;
    if (g.frames < c.patch_size || mel < c.patch_size)
      throw Error("load_hf_ast: " + src + ": source input " + std::to_string(g.frames) + " x " + std::to_string(mel) +
                  " is smaller than one patch");
    f0 = grid_extent(mel, c.patch_size, fs);
    t0 = grid_extent(g.frames, c.patch_size, ts);
    if (f0 * t0 != n0)
      throw Error("load_hf_ast: " + src + ": " + kPosName + " has " + std::to_string(n0) +
                  " patch rows, but a checkpoint for " + std::to_string(g.frames) + " frames x " + std::to_string(mel) +
                  " mel bins (strides " + std::to_string(fs) + "/" + std::to_string(ts) + ") has " +
                  std::to_string(f0) + " x " + std::to_string(t0) + " = " + std::to_string(f0 * t0));
  } else if (n0 == c.num_patches()) {
    f0 = c.f_dim(), t0 = c.t_dim();
  } else {
    f0 = c.f_dim();
    if (n0 % f0 != 0)
      throw Error("load_hf_ast: " + src + ": cannot infer the patch grid of " + kPosName + " (" +
                  std::to_string(n0) + " patch rows is not a multiple of the model's " + std::to_string(f0) +
                  " frequency patches); give source_frames/source_mel_bins");
    t0 = n0 / f0;
  }
  report.source_f_dim = f0;
  report.source_t_dim = t0;
  if (f0 != c.f_dim() || t0 != c.t_dim()) {
    pos = adapt_position_embeddings(pos, f0, t0, c.f_dim(), c.t_dim());
    report.position_embeddings_adapted = true;
  }

  // ---- head -----------------------------------------------------------------------------
  auto head_it = index.find(kHeadWeight);
  const bool has_head = head_it != index.end();
  if (has_head) report.source_num_classes = given[head_it->second].second.dim(0);
  const bool head_differs = !has_head || (given[head_it->second].second.ndim() == 2 &&
                                          given[head_it->second].second.dim(0) != c.num_classes &&
                                          given[head_it->second].second.dim(1) == c.hidden_size);
  if (head_differs) {
    if (!o.allow_new_head)
      throw Error("load_hf_ast: " + src + (has_head ? ": head has " + std::to_string(report.source_num_classes) +
                                                          " classes, the model " + std::to_string(c.num_classes)
                                                    : std::string(": has no classifier.* tensors")) +
                  " and allow_new_head is false");
    report.new_head = true;
    nn::NamedTensors kept;
    for (auto& kv : given)
      if (kv.first.rfind("classifier.", 0) != 0) kept.push_back(kv);
    given.swap(kept);
  }

  if (report.new_head) {
    // Check everything else strictly first (so a failure leaves the model untouched), then
    // load and re-initialise the head.
    nn::NamedTensors state = given;
    for (const auto& kv : model.state_dict())
      if (kv.first.rfind("classifier.", 0) == 0) state.push_back(kv);
    try {
      model.load_state_dict(state, true);
    } catch (const Error& e) {
      throw Error("load_hf_ast: " + src + ": " + e.what());
    }
    Generator gen(o.head_seed);
    model.reset_head(gen);
  } else {
    try {
      model.load_state_dict(given, true);
    } catch (const Error& e) {
      throw Error("load_hf_ast: " + src + ": " + e.what());
    }
  }
  return report;
}

}  // namespace

Tensor adapt_position_embeddings(const Tensor& pos, int64_t f0, int64_t t0, int64_t f_dim, int64_t t_dim) {
  if (!pos.defined() || pos.ndim() != 3 || pos.dim(0) != 1 || f0 <= 0 || t0 <= 0 || f_dim <= 0 || t_dim <= 0 ||
      pos.dim(1) != 2 + f0 * t0)
    throw Error("adapt_position_embeddings: expected (1, 2 + " + std::to_string(f0) + "*" + std::to_string(t0) +
                ", D) for a positive grid, got " + shape_str(pos) + " -> " + std::to_string(f_dim) + "x" +
                std::to_string(t_dim));
  const int64_t D = pos.dim(2);
  const float* p = pos.data();
  // Patch rows (N, D) -> grid (D, f0, t0), as the original's transpose(1,2).reshape.
  std::vector<float> grid(size_t(D * f0 * t0));
  for (int64_t n = 0; n < f0 * t0; ++n)
    for (int64_t d = 0; d < D; ++d) grid[size_t(d * f0 * t0 + n)] = p[(2 + n) * D + d];
  if (t_dim != t0) grid = adapt_time(grid, D, f0, t0, t_dim);
  if (f_dim != f0) grid = adapt_freq(grid, D, f0, t_dim, f_dim);
  Tensor out = empty({1, 2 + f_dim * t_dim, D});
  float* q = out.data();
  for (int64_t i = 0; i < 2 * D; ++i) q[i] = p[i];
  const int64_t n1 = f_dim * t_dim;
  for (int64_t n = 0; n < n1; ++n)
    for (int64_t d = 0; d < D; ++d) q[(2 + n) * D + d] = grid[size_t(d * n1 + n)];
  return out;
}

bool hf_model_config(const std::string& path, int64_t frames, int64_t mel_bins, nn::AstConfig& config,
                     std::vector<std::string>* class_names) {
  const auto json_path = std::filesystem::path(path).parent_path() / "config.json";
  if (!std::filesystem::exists(json_path)) return false;
  const std::string where = json_path.string();
  std::ifstream in(json_path);
  nlohmann::json j;
  try {
    in >> j;
  } catch (const std::exception& e) {
    throw Error(where + ": not valid JSON: " + e.what());
  }
  auto need = [&](const char* key) -> int64_t {
    if (!j.contains(key) || !j[key].is_number_integer())
      throw Error(where + ": '" + key + "' missing or not an integer (an HF ASTConfig is expected)");
    return j[key].get<int64_t>();
  };
  nn::AstConfig c;
  c.hidden_size = need("hidden_size");
  c.num_layers = need("num_hidden_layers");
  c.num_heads = need("num_attention_heads");
  const int64_t inter = need("intermediate_size");
  if (c.hidden_size <= 0 || inter % c.hidden_size != 0)
    throw Error(where + ": intermediate_size " + std::to_string(inter) + " is not a multiple of hidden_size " +
                std::to_string(c.hidden_size));
  c.mlp_ratio = inter / c.hidden_size;
  if (j.contains("patch_size") && need("patch_size") != 16)
    throw Error(where + ": patch_size " + std::to_string(need("patch_size")) + ", ipress's AST uses 16");
  if (j.contains("hidden_act") && j["hidden_act"] != "gelu")
    throw Error(where + ": hidden_act " + j["hidden_act"].dump() + ", ipress's AST uses exact gelu");
  if (j.contains("qkv_bias") && j["qkv_bias"] == false)
    throw Error(where + ": qkv_bias false, ipress's AST has query/key/value biases");
  c.fstride = j.contains("frequency_stride") ? need("frequency_stride") : 10;
  c.tstride = j.contains("time_stride") ? need("time_stride") : 10;
  if (j.contains("layer_norm_eps") && j["layer_norm_eps"].is_number())
    c.layer_norm_eps = j["layer_norm_eps"].get<float>();
  c.max_length = frames;
  c.num_mel_bins = mel_bins;
  // class count: the checkpoint's head if it has one, else id2label, else AudioSet's 527
  const SafetensorsFile file = read_safetensors(path);
  std::vector<std::string> names;
  if (j.contains("id2label") && j["id2label"].is_object()) {
    names.resize(j["id2label"].size());
    for (auto it = j["id2label"].begin(); it != j["id2label"].end(); ++it) {
      size_t k = 0;
      try {
        k = std::stoul(it.key());
      } catch (const std::exception&) {
        throw Error(where + ": id2label key '" + it.key() + "' is not an index");
      }
      if (k >= names.size() || !it.value().is_string()) throw Error(where + ": id2label is not 0..N-1 -> name");
      names[k] = it.value().get<std::string>();
    }
  }
  const std::string head = "classifier.dense.weight";
  if (file.contains(head))
    c.num_classes = file.at(head).shape.at(0);
  else
    c.num_classes = names.empty() ? 527 : static_cast<int64_t>(names.size());
  if (!names.empty() && static_cast<int64_t>(names.size()) != c.num_classes) names.clear();  // head wins
  try {
    c.validate();
  } catch (const Error& e) {
    throw Error(where + ": " + e.what());
  }
  config = c;
  if (class_names) *class_names = names;
  return true;
}

AstImportReport load_hf_ast(nn::AST& model, const SafetensorsFile& file, const AstImportOptions& options) {
  return load_impl(model, file, options, SourceGrid{});
}

AstImportReport load_hf_ast(nn::AST& model, const std::string& path, const AstImportOptions& options) {
  SafetensorsFile file = read_safetensors(path);
  SourceGrid g;
  if (options.read_config_json && options.source_frames <= 0) {
    const auto json = std::filesystem::path(path).parent_path() / "config.json";
    if (std::filesystem::exists(json)) g = read_hf_config(json.string());
  }
  return load_impl(model, file, options, g);
}

}  // namespace ipress::io
