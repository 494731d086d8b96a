// AST checkpoints and inference over windows (ast/checkpoint.h).
#include "ipress/ast/checkpoint.h"

#include <algorithm>
#include <memory>
#include <nlohmann/json.hpp>
#include <numeric>

#include "ipress/base/dist.h"
#include "ipress/base/interrupt.h"
#include "ipress/base/error.h"
#include "ipress/base/progress.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"

namespace ipress::ast {

using nlohmann::json;

void check_frontend(const nn::AstConfig& cfg, const std::string& what) {
  if (cfg.max_length != data::kWindowFrames || cfg.num_mel_bins != data::kWindowBins)
    throw Error(what + ": AST input size " + std::to_string(cfg.max_length) + " frames x " +
                std::to_string(cfg.num_mel_bins) + " mel bins does not match the audio frontend's " +
                std::to_string(data::kWindowFrames) + " x " + std::to_string(data::kWindowBins) + " (3 s at 16 kHz)");
}

AstCheckpoint load_ast_checkpoint(const std::string& path) {
  io::CheckpointMeta meta = io::read_checkpoint_meta(path);
  if (meta.model_type != "ast")
    throw Error(path + ": holds a '" + meta.model_type + "' model, expected an AST checkpoint (model_type 'ast')");
  AstCheckpoint ck;
  ck.model = io::build_checkpoint_model(path, [&] {
    nn::AstConfig cfg = nn::AstConfig::from_json(meta.model_config);
    cfg.validate();
    check_frontend(cfg, path);
    Generator gen(0);
    return std::make_shared<nn::AST>(cfg, gen);
  });
  ck.meta = io::load_checkpoint(path, *ck.model, "ast", meta.model_config);
  auto get = [&](const char* k) -> std::string {
    auto it = ck.meta.extra.find(k);
    return it == ck.meta.extra.end() ? std::string() : it->second;
  };
  auto number = [&](const char* k, float fallback) {
    const std::string v = get(k);
    if (v.empty()) return fallback;
    char* end = nullptr;
    const float x = std::strtof(v.c_str(), &end);
    if (end == v.c_str() || *end != '\0' || !std::isfinite(x))
      throw Error(path + ": metadata " + k + " is '" + v + "', not a finite number");
    return x;
  };
  ck.norm.mean = number("audio.norm_mean", ck.norm.mean);
  ck.norm.std = number("audio.norm_std", ck.norm.std);
  if (!(ck.norm.std > 0)) throw Error(path + ": metadata audio.norm_std must be > 0");
  ck.task = get("ast.task");
  if (!get("ast.classes").empty()) {
    const json names = json::parse(get("ast.classes"), nullptr, /*allow_exceptions=*/false);
    if (!names.is_array() || !std::all_of(names.begin(), names.end(), [](const json& n) { return n.is_string(); }))
      throw Error(path + ": metadata ast.classes is not a JSON list of names");
    ck.classes = names.get<std::vector<std::string>>();
  }
  return ck;
}

void save_ast_checkpoint(const std::string& path, const nn::AST& model, const audio::NormStats& norm, const std::string& task,
                         const std::vector<std::string>& classes, int64_t step, std::map<std::string, std::string> extra,
                         const optim::Adam* optimizer) {
  io::CheckpointMeta meta;
  meta.model_type = "ast";
  meta.model_config = model.config().to_json();
  meta.step = step;
  meta.extra = std::move(extra);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9g", norm.mean);
  meta.extra["audio.norm_mean"] = buf;
  std::snprintf(buf, sizeof buf, "%.9g", norm.std);
  meta.extra["audio.norm_std"] = buf;
  meta.extra["ast.task"] = task;
  meta.extra["ast.classes"] = json(classes).dump();
  io::save_checkpoint(path, model, meta, optimizer);
}

data::WindowOutputs infer_windows(nn::AST& model, const data::AudioWindows& windows, const audio::NormStats& norm, int batch,
                            const std::string& progress_label, nn::AstTokens tokens) {
  std::vector<int64_t> all(static_cast<size_t>(windows.size()));
  std::iota(all.begin(), all.end(), 0);
  return infer_windows(model, windows, all, norm, batch, progress_label, tokens);
}

data::WindowOutputs infer_windows(nn::AST& model, const data::AudioWindows& windows, const std::vector<int64_t>& which,
                            const audio::NormStats& norm, int batch, const std::string& progress_label,
                            nn::AstTokens tokens) {
  if (batch <= 0) throw Error("infer_windows: batch must be positive");
  const bool was_training = model.is_training();
  model.eval();
  NoGradGuard no_grad;
  data::WindowOutputs out;
  out.n = static_cast<int64_t>(which.size());
  out.dim = model.config().hidden_size;
  out.classes = model.config().num_classes;
  out.embedding.resize(static_cast<size_t>(out.n * out.dim));
  const bool patches = tokens == nn::AstTokens::All;
  if (patches) out.patch_max.resize(static_cast<size_t>(out.n * out.dim));
  out.logits.resize(static_cast<size_t>(out.n * out.classes));
  const int64_t wsize = data::kWindowFrames * data::kWindowBins;
  std::unique_ptr<ProgressBar> bar;
  // Under MPI each rank runs a contiguous block of the batches (the same batches as one process)
  // and the ranks exchange their outputs.
  const int64_t batches = (out.n + batch - 1) / batch;
  const dist::Slice mine = dist::block_of(batches);
  const int64_t first = std::min(out.n, mine.begin * batch), last = std::min(out.n, mine.end * batch);
  if (!progress_label.empty()) bar = std::make_unique<ProgressBar>(progress_label, last - first, "windows");
  for (int64_t k0 = first; k0 < last; k0 += batch) {
    throw_if_stop_requested(progress_label.empty() ? "AST inference" : progress_label,
                            "after " + std::to_string(k0) + " of " + std::to_string(out.n) + " windows", "rerun to start again");
    const int64_t b = std::min<int64_t>(batch, out.n - k0);
    Tensor x = empty(Shape{b, data::kWindowFrames, data::kWindowBins});
    for (int64_t i = 0; i < b; ++i) {
      auto [e, t] = windows.locate(which[static_cast<size_t>(k0 + i)]);
      windows.window(e, t, x.data() + i * wsize, norm);
    }
    nn::AstOutput o = model.forward(x, tokens);
    std::copy(o.embedding.data(), o.embedding.data() + b * out.dim, out.embedding.begin() + k0 * out.dim);
    if (patches) {
      const Tensor pm = nn::ast_pooled(o, nn::AstPooling::PatchMax);
      std::copy(pm.data(), pm.data() + b * out.dim, out.patch_max.begin() + k0 * out.dim);
    }
    std::copy(o.logits.data(), o.logits.data() + b * out.classes, out.logits.begin() + k0 * out.classes);
    if (bar) bar->advance(b);
  }
  if (bar) bar->finish();
  model.train(was_training);
  if (dist::active()) {
    auto gather = [&](std::vector<float>& v, int64_t per_window) {
      v = dist::allgatherv(std::vector<float>(v.begin() + first * per_window, v.begin() + last * per_window));
      if (int64_t(v.size()) != out.n * per_window) throw Error("infer_windows: the ranks' outputs do not add up");
    };
    gather(out.embedding, out.dim);
    if (patches) gather(out.patch_max, out.dim);
    gather(out.logits, out.classes);
  }
  return out;
}

}  // namespace ipress::ast
