// Click detector fine-tuning (ast/click_detector.h).
#include "ipress/ast/click_detector.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numeric>
#include <optional>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ipress/ast/mixing.h"
#include "ipress/ast/probe.h"
#include "ipress/audio/fbank.h"
#include "ipress/audio/microphone.h"
#include "ipress/audio/resample.h"
#include "ipress/base/dist.h"
#include "ipress/base/interrupt.h"
#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"
#include "ipress/base/progress.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/data/feature_cache.h"
#include "ipress/optim/adam.h"
#include "ipress/optim/data_parallel.h"
#include "ipress/optim/schedule.h"

namespace ipress::ast {

using nlohmann::json;

// ---- metrics -----------------------------------------------------------------------------------



LatencyStats detection_latency(const data::AudioWindows& windows, const std::vector<float>& prob, double threshold) {
  if (static_cast<int64_t>(prob.size()) != windows.size()) throw Error("detection_latency: predictions do not match the windows");
  LatencyStats s;
  std::vector<double> lat;
  int64_t offset = 0;
  for (int64_t e = 0; e < windows.num_episodes(); ++e) {
    const data::EpisodeAudio& ep = windows.episode(e);
    if (ep.press_step >= 0) {
      ++s.presses;
      for (int64_t t = ep.press_step; t < ep.num_steps; ++t)
        if (prob[static_cast<size_t>(offset + t)] >= threshold) { lat.push_back(static_cast<double>(t - ep.press_step)); break; }
    }
    offset += ep.num_steps;
  }
  s.detected = static_cast<int64_t>(lat.size());
  if (!lat.empty()) {
    std::sort(lat.begin(), lat.end());
    s.mean_steps = std::accumulate(lat.begin(), lat.end(), 0.0) / lat.size();
    const size_t h = lat.size() / 2;
    s.median_steps = lat.size() % 2 ? lat[h] : 0.5 * (lat[h - 1] + lat[h]);
    s.max_steps = lat.back();
  }
  return s;
}

ErrorProfile error_profile(const data::AudioWindows& windows, const std::vector<float>& prob, double threshold,
                           int onset_steps, int contact_steps, int max_episodes) {
  if (static_cast<int64_t>(prob.size()) != windows.size()) throw Error("error_profile: predictions do not match the windows");
  if (onset_steps < 0 || contact_steps < 0 || max_episodes < 0)
    throw Error("error_profile: onset_steps, contact_steps and max_episodes must be >= 0");
  ErrorProfile r;
  std::vector<std::pair<int64_t, int64_t>> per_episode;  // (fp count, episode index)
  int64_t offset = 0;
  for (int64_t e = 0; e < windows.num_episodes(); ++e) {
    const data::EpisodeAudio& ep = windows.episode(e);
    const std::vector<int64_t> onsets = data::press_onsets(ep);
    int64_t ep_fp = 0;
    for (int64_t t = 0; t < ep.num_steps; ++t) {
      const bool p = prob[static_cast<size_t>(offset + t)] >= threshold, y = ep.labels[static_cast<size_t>(t)] != 0;
      if (p == y) continue;
      // the latest onset <= t and the first onset > t (onsets are sorted)
      const auto next = std::upper_bound(onsets.begin(), onsets.end(), t);
      const bool has_prev = next != onsets.begin();
      if (y) {
        ++r.fn;
        if (has_prev && t - *(next - 1) < onset_steps) ++r.fn_onset;
      } else {
        ++r.fp;
        ++ep_fp;
        if (next != onsets.end() && *next - t <= contact_steps) ++r.fp_contact;
        else if (has_prev) ++r.fp_after;
      }
    }
    if (ep_fp > 0) per_episode.push_back({ep_fp, e});
    offset += ep.num_steps;
  }
  std::stable_sort(per_episode.begin(), per_episode.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  for (size_t i = 0; i < per_episode.size() && static_cast<int>(i) < max_episodes; ++i)
    r.fp_episodes.push_back({windows.episode(per_episode[i].second).name, per_episode[i].first});
  return r;
}

// ---- report ----------------------------------------------------------------------------------------

namespace {

json metrics_json(const BinaryMetrics& m) {
  return json{{"n", m.n}, {"threshold", m.threshold}, {"precision", m.precision}, {"recall", m.recall}, {"f1", m.f1},
              {"accuracy", m.accuracy}, {"fn_rate", m.fn_rate}, {"fp_rate", m.fp_rate}, {"roc_auc", m.roc_auc},
              {"confusion", {{"tp", m.tp}, {"fp", m.fp}, {"tn", m.tn}, {"fn", m.fn}}}};
}
json latency_json(const LatencyStats& s) {
  return json{{"presses", s.presses}, {"detected", s.detected}, {"mean_steps", s.mean_steps},
              {"median_steps", s.median_steps}, {"max_steps", s.max_steps}};
}

json errors_json(const ErrorProfile& e) {
  json worst = json::array();
  for (const auto& [name, n] : e.fp_episodes) worst.push_back({{"episode", name}, {"fp", n}});
  return json{{"fn", e.fn}, {"fn_onset", e.fn_onset}, {"fp", e.fp}, {"fp_contact", e.fp_contact},
              {"fp_after_press", e.fp_after}, {"fp_early", e.fp - e.fp_contact - e.fp_after},
              {"most_fp_episodes", worst}};
}
std::string errors_line(const char* split, const ErrorProfile& e, int onset_steps, int contact_steps) {
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "errors (%s): FN %lld (%lld in the first %d steps of a press), FP %lld (%lld in the %d steps before a "
                "press, %lld after one, %lld earlier)",
                split, static_cast<long long>(e.fn), static_cast<long long>(e.fn_onset), onset_steps,
                static_cast<long long>(e.fp), static_cast<long long>(e.fp_contact), contact_steps,
                static_cast<long long>(e.fp_after), static_cast<long long>(e.fp - e.fp_contact - e.fp_after));
  std::string s = buf;
  if (!e.fp_episodes.empty()) {
    s += "; most FP: ";
    for (size_t i = 0; i < e.fp_episodes.size(); ++i)
      s += (i ? ", " : "") + e.fp_episodes[i].first + " " + std::to_string(e.fp_episodes[i].second);
  }
  return s + "\n";
}

std::vector<float> sigmoid_of(const std::vector<float>& logits) {
  std::vector<float> p(logits.size());
  for (size_t i = 0; i < p.size(); ++i) p[i] = 1.0f / (1.0f + std::exp(-logits[i]));
  return p;
}

std::vector<uint8_t> all_labels(const data::AudioWindows& w) {
  std::vector<uint8_t> y;
  y.reserve(static_cast<size_t>(w.size()));
  for (int64_t e = 0; e < w.num_episodes(); ++e)
    y.insert(y.end(), w.episode(e).labels.begin(), w.episode(e).labels.end());
  return y;
}

}  // namespace

std::string FinetuneReport::json() const {
  nlohmann::json j;
  j["model_head"] = "one logit, p(pressed) = sigmoid(logit)";
  j["imbalance"] = balanced ? "balanced sampling (all positives, all negatives within hard_radius steps of a press, "
                              "a fresh random sample of the other negatives each epoch) + BCE-with-logits, pos_weight = "
                              "sampled negatives / positives"
                            : "BCE-with-logits, pos_weight = negatives / positives of the training windows";
  j["windows_per_epoch"] = epoch_windows;
  j["press_emphasis"] = {{"weight", press_emphasis}, {"windows", emphasised_windows},
                         {"what", "windows from contact_steps before to onset_steps after each press onset, drawn "
                                  "weight times per epoch"}};
  j["train_eval_windows"] = train_eval_windows;
  j["pos_weight"] = pos_weight;
  j["epochs"] = epochs;
  j["lr"] = lr;
  j["windows"] = {{"train", train_windows}, {"valid", valid_windows}, {"train_positive", train_positive},
                  {"valid_positive", valid_positive}};
  j["distractor_mix"] = distractor_mix;
  j["motor_mix"] = motor_mix;
  j["head_init"] = head_from_probe ? "linear probe (LP-FT)" : "random";
  j["epoch_loss"] = epoch_loss;
  nlohmann::json ev = nlohmann::json::array();
  for (size_t i = 0; i < epoch_valid.size(); ++i) {
    nlohmann::json m = metrics_json(epoch_valid[i]);
    if (i < epoch_valid_epochs.size()) m["epoch"] = epoch_valid_epochs[i];
    ev.push_back(std::move(m));
  }
  j["epoch_valid"] = ev;
  j["train"] = metrics_json(train);
  j["valid"] = metrics_json(valid);
  j["latency"] = {{"train", latency_json(train_latency)}, {"valid", latency_json(valid_latency)}};
  j["errors"] = {{"what", "false negatives in the first onset_steps of a press, false positives within contact_steps "
                          "before one, after one, or earlier; the episodes with the most false positives"},
                 {"onset_steps", onset_steps}, {"contact_steps", contact_steps}, {"valid", errors_json(valid_errors)}};
  if (!balanced) j["errors"]["train"] = errors_json(train_errors);
  if (probed)
    j["linear_probe_generic"] = {{"what", "class-balanced logistic regression on the init (generic) encoder's pooled "
                                          "embedding after its head LayerNorm, trained on the train windows"},
                                 {"train", metrics_json(probe_train)}, {"valid", metrics_json(probe_valid)}};
  j["train_seconds"] = train_seconds;
  j["windows_per_second"] = windows_per_second;
  return j.dump(2) + "\n";
}

std::string FinetuneReport::table() const {
  std::ostringstream s;
  char buf[256];
  s << "split        n   prec    rec     F1  FNrate FPrate  ROC-AUC  thr   TP   FP    TN   FN\n";
  auto row = [&](const char* name, const BinaryMetrics& m) {
    std::snprintf(buf, sizeof buf, "%-9s %5lld %6.4f %6.4f %6.4f %6.4f %6.4f %7.4f %5.2f %4lld %4lld %5lld %4lld\n", name,
                  static_cast<long long>(m.n), m.precision, m.recall, m.f1, m.fn_rate, m.fp_rate, m.roc_auc, m.threshold,
                  static_cast<long long>(m.tp), static_cast<long long>(m.fp), static_cast<long long>(m.tn),
                  static_cast<long long>(m.fn));
    s << buf;
  };
  row("train", train);
  row("valid", valid);
  if (probed) { row("probe-tr", probe_train); row("probe-va", probe_valid); }
  std::snprintf(buf, sizeof buf, "detection latency (valid): %lld/%lld presses detected, mean %.2f, median %.1f, max %.0f steps\n",
                static_cast<long long>(valid_latency.detected), static_cast<long long>(valid_latency.presses),
                valid_latency.mean_steps, valid_latency.median_steps, valid_latency.max_steps);
  s << buf;
  s << errors_line("valid", valid_errors, onset_steps, contact_steps);
  return s.str();
}

// ---- fine-tuning ------------------------------------------------------------------------------------

namespace {

// FinetuneOptions::features_out: the rows of the two splits' outputs in the dataset's episode order.
void write_features(const FinetuneOptions& o, const data::DatasetReader& reader, const data::AudioWindows& train_w,
                    const data::WindowOutputs& train_out, const data::AudioWindows& valid_w, const data::WindowOutputs& valid_out) {
  std::map<std::string, std::pair<const data::WindowOutputs*, int64_t>> rows_of;  // episode -> (outputs, first row)
  for (auto [w, out] : {std::pair{&train_w, &train_out}, std::pair{&valid_w, &valid_out}}) {
    int64_t k = 0;
    for (int64_t e = 0; e < w->num_episodes(); ++e) {
      rows_of[w->episode(e).name] = {out, k};
      k += w->episode(e).num_steps;
    }
  }
  data::WindowOutputs all;
  all.dim = train_out.dim;
  all.classes = train_out.classes;
  for (const std::string& name : reader.episodes()) {
    const auto [out, k0] = rows_of.at(name);
    const int64_t T = reader.meta(name).num_samples;
    all.embedding.insert(all.embedding.end(), out->embedding.begin() + k0 * all.dim, out->embedding.begin() + (k0 + T) * all.dim);
    all.patch_max.insert(all.patch_max.end(), out->patch_max.begin() + k0 * all.dim, out->patch_max.begin() + (k0 + T) * all.dim);
    all.logits.insert(all.logits.end(), out->logits.begin() + k0 * all.classes, out->logits.begin() + (k0 + T) * all.classes);
    all.n += T;
  }
  char thr[32];  // the threshold as the checkpoint records it (click.threshold), so as `features` reads it
  std::snprintf(thr, sizeof thr, "%.6g", o.threshold);
  data::write_feature_cache(o.features_out, reader, o.out, "click", std::stod(thr), all);
  if (!o.quiet) std::fprintf(stderr, "finetune-ast: wrote the feature cache %s (%lld steps)\n", o.features_out.c_str(),
                             static_cast<long long>(all.n));
}

}  // namespace

namespace {

// The options resolved against the preset (quick or paper), checked.
struct FinetuneSettings {
  double mix = 0;                   // distractor mixing probability
  int64_t max_steps_per_epoch = 0;  // 0: all
  int emphasis = 1;                 // press emphasis (1: off)
  int epochs = 0;
  double lr = 0;
  std::string report_path;
};

FinetuneSettings resolve_settings(const FinetuneOptions& o) {
  if (o.data.empty() || o.init.empty() || o.out.empty()) throw Error("finetune-ast: --data, --init and --out are required");
  if (o.preset != "quick" && o.preset != "paper") throw Error("finetune-ast: unknown preset '" + o.preset + "' (quick, paper)");
  if (o.batch <= 0) throw Error("finetune-ast: --batch must be positive");
  if (o.valid_every < 1) throw Error("finetune-ast: --valid-every must be >= 1, got " + std::to_string(o.valid_every));
  const bool quick = o.preset == "quick";
  FinetuneSettings s;
  s.mix = o.distractor_mix.value_or(quick ? 0.3 : 0.0);
  s.max_steps_per_epoch = o.max_steps_per_epoch.value_or(quick ? 150 : 0);
  if (!(s.mix >= 0 && s.mix <= 1))
    throw Error("finetune-ast: --distractor-mix is a probability in [0, 1], got " + std::to_string(s.mix));
  if (s.mix > 0 && !(o.distractor_rate_hz > 0))
    throw Error("finetune-ast: distractor_rate_hz must be > 0 when mixing foreign sounds");
  if (!(o.motor_mix >= 0 && o.motor_mix <= 1))
    throw Error("finetune-ast: --motor-mix is a probability in [0, 1], got " + std::to_string(o.motor_mix));
  if (o.motor_mix > 0 && !(o.motor_max_speed_mps > 0))
    throw Error("finetune-ast: motor_max_speed_mps must be > 0 when mixing motor sound");
  if (s.max_steps_per_epoch < 0) throw Error("finetune-ast: --max-steps-per-epoch must be >= 0");
  s.emphasis = o.press_emphasis == 0 ? 1 : o.press_emphasis;
  if (s.emphasis < 1 || o.onset_steps < 0 || o.contact_steps < 0)
    throw Error("finetune-ast: --press-emphasis must be >= 1 (1: off; 0: the preset's) and the onset/contact step counts >= 0");
  s.epochs = o.epochs > 0 ? o.epochs : (quick ? 16 : 10);
  s.lr = o.lr > 0 ? o.lr : (o.preset == "paper" ? 1e-5 : 2e-4);
  s.report_path = o.report;
  if (s.report_path.empty()) {
    std::filesystem::path p(o.out);
    s.report_path = (p.parent_path() / (p.stem().string() + ".json")).string();
  }
  if (!o.features_out.empty()) {
    const auto same = [](const std::string& a, const std::string& b) {
      return std::filesystem::weakly_canonical(a) == std::filesystem::weakly_canonical(b);
    };
    if (same(o.features_out, o.out) || same(o.features_out, s.report_path) || same(o.features_out, o.data) ||
        same(o.features_out, o.init))
      throw Error("finetune-ast: --features " + o.features_out +
                  " is the path of the checkpoint, the report, --data or --init; give the cache its own file");
  }
  return s;
}

// Which training windows (flat indices) an epoch draws: all of them, or the balanced sample
// (positives, hard negatives within hard_radius of a press, n_easy easy ones); the emphasised
// windows around a press onset come emphasis - 1 extra times on top.
struct EpochPlan {
  std::vector<int64_t> positives, hard, easy, emphasised;
  bool balanced = false;
  int64_t n_easy = 0, train_windows = 0, windows = 0;
  int emphasis = 1;
};

EpochPlan plan_epochs(const data::AudioWindows& train_w, const FinetuneOptions& o, int emphasis) {
  EpochPlan plan;
  plan.train_windows = train_w.size();
  plan.emphasis = emphasis;
  int64_t k = 0;
  for (int64_t e = 0; e < train_w.num_episodes(); ++e) {
    const data::EpisodeAudio& ep = train_w.episode(e);
    const std::vector<int64_t> press_steps = data::press_onsets(ep);
    for (int64_t t = 0; t < ep.num_steps; ++t, ++k) {
      bool around = false;
      for (int64_t p : press_steps) around = around || (t >= p - o.contact_steps && t < p + o.onset_steps);
      if (around) plan.emphasised.push_back(k);
      if (ep.labels[static_cast<size_t>(t)]) {
        plan.positives.push_back(k);
        continue;
      }
      bool near = false;
      for (int64_t p : press_steps) near = near || std::abs(t - p) <= o.hard_radius;
      (near ? plan.hard : plan.easy).push_back(k);
    }
  }
  if (emphasis == 1) plan.emphasised.clear();
  plan.balanced = o.negatives_per_positive > 0;
  plan.n_easy = plan.balanced ? std::min<int64_t>(static_cast<int64_t>(plan.easy.size()),
                                                  o.negatives_per_positive * static_cast<int64_t>(plan.positives.size()))
                              : 0;
  // In balanced mode every emphasised window is already in the epoch (positive or within
  // hard_radius) or may be drawn as an easy negative; its extra copies come on top either way.
  plan.windows = (plan.balanced ? static_cast<int64_t>(plan.positives.size() + plan.hard.size()) + plan.n_easy
                                : plan.train_windows) +
                 static_cast<int64_t>(plan.emphasised.size()) * (emphasis - 1);
  return plan;
}

// The balanced sample's positives and hard negatives plus n_easy easy ones drawn from gen
// (partial Fisher-Yates: distinct), in that order.
std::vector<int64_t> balanced_draw(const EpochPlan& plan, Generator& gen) {
  std::vector<int64_t> out = plan.positives;
  out.insert(out.end(), plan.hard.begin(), plan.hard.end());
  std::vector<int64_t> pool = plan.easy;
  for (int64_t i = 0; i < plan.n_easy; ++i) {
    const int64_t j = i + static_cast<int64_t>(gen.uniform_int(static_cast<uint64_t>(pool.size() - i)));
    std::swap(pool[static_cast<size_t>(i)], pool[static_cast<size_t>(j)]);
    out.push_back(pool[static_cast<size_t>(i)]);
  }
  return out;
}

// The train-split evaluation set: all windows, or (balanced) one seed-derived balanced draw.
std::vector<int64_t> train_eval_windows(const EpochPlan& plan, uint64_t seed) {
  std::vector<int64_t> eval;
  if (plan.balanced) {
    Generator eg = Generator::derive(seed, 2);
    eval = balanced_draw(plan, eg);
    std::sort(eval.begin(), eval.end());
  } else {
    eval.resize(static_cast<size_t>(plan.train_windows));
    std::iota(eval.begin(), eval.end(), 0);
  }
  return eval;
}

// One epoch's windows in training order (drawn from the epoch's generator).
std::vector<int64_t> epoch_order(const EpochPlan& plan, Generator& gen) {
  std::vector<int64_t> order;
  if (plan.balanced) {
    order = balanced_draw(plan, gen);
  } else {
    order.resize(static_cast<size_t>(plan.train_windows));
    std::iota(order.begin(), order.end(), 0);
  }
  for (int r = 1; r < plan.emphasis; ++r) order.insert(order.end(), plan.emphasised.begin(), plan.emphasised.end());
  for (int64_t i = static_cast<int64_t>(order.size()) - 1; i > 0; --i)
    std::swap(order[static_cast<size_t>(i)], order[static_cast<size_t>(gen.uniform_int(static_cast<uint64_t>(i + 1)))]);
  return order;
}

// Linear probe on the generic encoder's pooled embedding after its head LayerNorm (the premise:
// it is not a click detector already); fills the report's probe metrics.
LogisticProbe probe_encoder(nn::AST& encoder, const data::AudioWindows& train_w, const std::vector<int64_t>& eval_train,
                            const std::vector<uint8_t>& ytr_eval, const data::AudioWindows& valid_w,
                            const std::vector<uint8_t>& yva, const audio::NormStats& norm, const FinetuneOptions& o,
                            FinetuneReport& rep) {
  data::WindowOutputs etr = infer_windows(encoder, train_w, eval_train, norm, o.batch,
                                          o.quiet ? "" : "probe (train embeddings)", nn::AstTokens::Summary);
  data::WindowOutputs eva =
      infer_windows(encoder, valid_w, norm, o.batch, o.quiet ? "" : "probe (valid embeddings)", nn::AstTokens::Summary);
  auto head_features = [&](const data::WindowOutputs& w) {
    NoGradGuard ng;
    return encoder.head_layernorm->forward(from_vector(w.embedding, Shape{w.n, w.dim})).to_vector();
  };
  const std::vector<float> ztr = head_features(etr), zva = head_features(eva);
  LogisticProbe probe = fit_logistic_probe(ztr, ytr_eval, etr.dim);
  rep.probe_train = binary_metrics(probe.predict(ztr), ytr_eval, o.threshold);
  rep.probe_valid = binary_metrics(probe.predict(zva), yva, o.threshold);
  rep.probed = true;
  return probe;
}

// The click model: the init encoder with a fresh one-logit head (or the probe's, LP-FT).
std::shared_ptr<nn::AST> click_model(const nn::AST& init, uint64_t seed, const LogisticProbe* head) {
  nn::AstConfig cfg = init.config();
  cfg.num_classes = 1;
  Generator head_gen = Generator::derive(seed, 1);
  auto model = std::make_shared<nn::AST>(cfg, head_gen);
  nn::NamedTensors keep;
  for (auto& kv : init.state_dict())
    if (kv.first.rfind("classifier.dense.", 0) != 0) keep.push_back(kv);
  model->load_state_dict(keep, /*strict=*/false);
  if (head) {
    NoGradGuard ng;
    model->head_dense->weight.copy_(from_vector(head->raw_weight(), model->head_dense->weight.shape()));
    model->head_dense->bias.copy_(from_vector({head->raw_bias()}, model->head_dense->bias.shape()));
  }
  return model;
}

// Foreign sound and motor sound (log-mel tracks) mixed into training windows.
struct MixTracks {
  std::vector<float> distractor, motor;
  int64_t distractor_frames = 0, motor_frames = 0;
};

MixTracks mix_tracks(const FinetuneOptions& o, double mix) {
  MixTracks m;
  if (mix > 0) {
    m.distractor = distractor_track_fbank(120.0, o.distractor_rate_hz, Generator::derive(o.seed, 3).next_u64());
    m.distractor_frames = static_cast<int64_t>(m.distractor.size()) / data::kWindowBins;
  }
  if (o.motor_mix > 0) {
    m.motor = motor_track_fbank(120.0, o.motor_max_speed_mps, Generator::derive(o.seed, 4).next_u64());
    m.motor_frames = static_cast<int64_t>(m.motor.size()) / data::kWindowBins;
  }
  return m;
}

// One training window as the model sees it: mixing, SpecAugment, normalisation (draws from gen).
void training_window(const data::AudioWindows& train_w, int64_t e, int64_t t, const MixTracks& tracks, double mix,
                     const FinetuneOptions& o, const audio::NormStats& norm, Generator& gen, std::vector<float>& raw) {
  train_w.raw_window(e, t, raw.data());
  if (mix > 0 && gen.uniform() < mix)
    mix_log_mel(raw.data(), data::kWindowFrames, tracks.distractor,
                static_cast<int64_t>(gen.uniform_int(static_cast<uint64_t>(tracks.distractor_frames - data::kWindowFrames + 1))));
  if (o.motor_mix > 0 && gen.uniform() < o.motor_mix)
    mix_log_mel(raw.data(), data::kWindowFrames, tracks.motor,
                static_cast<int64_t>(gen.uniform_int(static_cast<uint64_t>(tracks.motor_frames - data::kWindowFrames + 1))));
  // masks at the dataset mean (normalised 0): AST's 0 before normalisation would be
  // (0 - mean) / (2 std) = +2.6 for the cell's quiet audio (mean -10.6, std 2.0), a loud band
  // across the whole window that looks more like a click than the click does
  audio::spec_augment(raw, data::kWindowBins, o.freq_mask, o.time_mask, gen, norm.mean);
  audio::normalise(raw, norm);
}

// The fine-tuning loop's state: the model, its optimiser and schedule, the epoch plan.
struct Finetuner {
  const FinetuneOptions& o;
  const FinetuneSettings& s;
  const data::AudioWindows& train_w;
  const EpochPlan& plan;
  const audio::NormStats& norm;
  std::shared_ptr<nn::AST> model;
  optim::AdamW opt;
  int64_t steps_per_epoch;
  optim::CosineWarmupSchedule sched;
  MixTracks tracks;
  Tensor pos_weight;
  optim::GradientReducer reducer;
  int64_t step = 0, trained_windows = 0;

  Finetuner(const FinetuneOptions& o_, const FinetuneSettings& s_, const data::AudioWindows& train_w_, const EpochPlan& plan_,
            const audio::NormStats& norm_, std::shared_ptr<nn::AST> model_, double pos_weight_)
      : o(o_), s(s_), train_w(train_w_), plan(plan_), norm(norm_), model(std::move(model_)),
        opt(model->parameters(), adamw_options(s_.lr, o_.weight_decay)),
        steps_per_epoch(epoch_steps(plan_.windows, o_.batch, s_.max_steps_per_epoch)),
        sched(s_.lr, std::min<int64_t>(100, steps_per_epoch * s_.epochs / 10), steps_per_epoch * s_.epochs),
        tracks(mix_tracks(o_, s_.mix)), pos_weight(from_vector({static_cast<float>(pos_weight_)}, Shape{1})),
        reducer(model->parameters()) {
    optim::check_same_start(*model, "finetune-ast");
  }

  /// Under MPI: rank 0's resumed state (weights, optimiser, step) onto every rank.
  void share_state() {
    if (!dist::active()) return;
    optim::broadcast_module(*model);
    optim::broadcast_optimizer(opt);
    dist::broadcast(&step, sizeof step);
    optim::check_same_start(*model, "finetune-ast --resume");
  }

  static optim::AdamWOptions adamw_options(double lr, double weight_decay) {
    optim::AdamWOptions a;
    a.lr = lr;
    a.weight_decay = weight_decay;
    return a;
  }
  static int64_t epoch_steps(int64_t windows, int batch, int64_t max_steps) {
    int64_t n = (windows + batch - 1) / batch;
    return max_steps > 0 ? std::min(n, max_steps) : n;
  }

  /// Continues from the checkpoint at out (weights, optimiser, step, the epoch losses); returns
  /// the number of epochs done.
  int resume(FinetuneReport& rep) {
    io::CheckpointMeta meta = io::load_checkpoint(o.out, *model, "ast", model->config().to_json(), &opt);
    auto it = meta.extra.find("finetune.epochs_done");
    if (it == meta.extra.end()) throw Error(o.out + ": not a finetune-ast checkpoint (no finetune.epochs_done)");
    step = meta.step;
    auto lit = meta.extra.find("finetune.epoch_loss");
    if (lit != meta.extra.end()) rep.epoch_loss = json::parse(lit->second).get<std::vector<double>>();
    return std::stoi(it->second);
  }

  /// One epoch; returns its mean loss.
  double train_epoch(int epoch) {
    Generator gen = Generator::derive(o.seed, 1000 + static_cast<uint64_t>(epoch));
    const std::vector<int64_t> order = epoch_order(plan, gen);
    model->train();
    double loss_sum = 0;
    ProgressBar bar("finetune-ast epoch " + std::to_string(epoch + 1) + "/" + std::to_string(s.epochs),
                    std::min(steps_per_epoch * o.batch, plan.windows), "windows",
                    o.quiet ? ProgressBar::Mode::Quiet : ProgressBar::Mode::Auto);
    const int64_t wsize = data::kWindowFrames * data::kWindowBins;
    std::vector<float> raw(static_cast<size_t>(wsize));
    for (int64_t k = 0; k < steps_per_epoch; ++k) {
      throw_if_stop_requested("finetune-ast", "in epoch " + std::to_string(epoch + 1) + " of " + std::to_string(s.epochs),
                              epoch > 0 ? "the checkpoint after epoch " + std::to_string(epoch) + " is kept in " + o.out +
                                              ": rerun with --resume to continue"
                                        : "no epoch was finished: rerun to start again");
      const int64_t k0 = k * o.batch;
      const int64_t b = std::min<int64_t>(o.batch, plan.windows - k0);
      // Under MPI this rank's rows of the batch (every rank draws the whole batch's augmentation,
      // in order), its loss weighted by its share, the gradients summed over the ranks. A batch
      // shorter than the job is computed whole on every rank, each with weight 1 / ranks.
      const bool split = b >= dist::size();
      const dist::Slice mine = split ? dist::block_of(b) : dist::Slice{0, b};
      const double share = split ? double(mine.count()) / double(b) : 1.0 / double(dist::size());
      Tensor x = empty(Shape{mine.count(), data::kWindowFrames, data::kWindowBins});
      std::vector<float> yv(static_cast<size_t>(mine.count()));
      for (int64_t i = 0; i < b; ++i) {
        auto [e, t] = train_w.locate(order[static_cast<size_t>(k0 + i)]);
        training_window(train_w, e, t, tracks, s.mix, o, norm, gen, raw);
        if (i < mine.begin || i >= mine.end) continue;
        std::copy(raw.begin(), raw.end(), x.data() + (i - mine.begin) * wsize);
        yv[static_cast<size_t>(i - mine.begin)] = train_w.label(e, t);
      }
      opt.set_lr(sched.lr(step));
      opt.zero_grad();
      // The loss reads the logits alone: the last layer runs for the summary tokens (the same bits).
      nn::AstOutput out = model->forward(x, nn::AstTokens::Summary);
      Tensor loss = bce_with_logits(out.logits, from_vector(yv, Shape{mine.count(), 1}), pos_weight);
      if (dist::active()) loss = mul(loss, float(share));
      loss.backward();
      reducer.reduce();
      opt.step();
      ++step;
      loss_sum += optim::sum_over_ranks(loss.item());
      trained_windows += b;
      bar.advance(b);
    }
    bar.finish();
    return loss_sum / std::max<int64_t>(1, steps_per_epoch);
  }

  void save(int epochs_done, const FinetuneReport& rep) {
    if (!dist::is_root()) return;  // rank 0 alone writes
    char thr[32];
    std::snprintf(thr, sizeof thr, "%.6g", o.threshold);
    save_ast_checkpoint(o.out, *model, norm, "click", {"pressed"}, step,
                        {{"finetune.epochs_done", std::to_string(epochs_done)},
                         {"finetune.epoch_loss", json(rep.epoch_loss).dump()},
                         {"finetune.data", o.data}, {"finetune.init", o.init}, {"click.threshold", thr}},
                        &opt);
  }
};

}  // namespace

FinetuneReport finetune_ast(const FinetuneOptions& o) {
  const FinetuneSettings s = resolve_settings(o);
  const ThreadCountScope thread_scope(o.threads);
  data::validate_dataset(o.data);  // the whole schema first (as train-policy)
  data::DatasetReader reader(o.data);
  const std::vector<std::string> train_names = data::split_episodes(reader, "train");
  const std::vector<std::string> valid_names = data::split_episodes(reader, "valid");
  AstCheckpoint init = load_ast_checkpoint(o.init);

  data::AudioWindows train_w(reader, train_names), valid_w(reader, valid_names);
  const audio::NormStats norm = train_w.norm_stats();
  const std::vector<uint8_t> ytr = all_labels(train_w), yva = all_labels(valid_w);
  FinetuneReport rep;
  rep.epochs = s.epochs;
  rep.lr = s.lr;
  rep.train_windows = train_w.size();
  rep.valid_windows = valid_w.size();
  for (uint8_t y : ytr) rep.train_positive += y;
  for (uint8_t y : yva) rep.valid_positive += y;
  if (rep.train_positive == 0)
    throw Error(o.data + ": the training split has no window with button_state 1 (no presses to learn)");
  rep.pos_weight = static_cast<double>(rep.train_windows - rep.train_positive) / rep.train_positive;

  const EpochPlan plan = plan_epochs(train_w, o, s.emphasis);
  rep.press_emphasis = s.emphasis;
  rep.emphasised_windows = static_cast<int64_t>(plan.emphasised.size());
  if (plan.balanced)
    rep.pos_weight = static_cast<double>(plan.windows - static_cast<int64_t>(plan.positives.size())) / plan.positives.size();
  rep.balanced = plan.balanced;
  rep.epoch_windows = plan.windows;
  if (!o.features_out.empty()) {
    if (plan.balanced)
      throw Error("finetune-ast: --features needs the final evaluation of every training window, not balanced sampling "
                  "(--negatives-per-positive)");
    if (train_names.size() + valid_names.size() != reader.episodes().size())
      throw Error(o.data + ": --features needs every episode in /mask/train or /mask/valid (" +
                  std::to_string(train_names.size() + valid_names.size()) + " of " +
                  std::to_string(reader.episodes().size()) + " are)");
  }
  const std::vector<int64_t> eval_train = train_eval_windows(plan, o.seed);
  rep.train_eval_windows = static_cast<int64_t>(eval_train.size());
  std::vector<uint8_t> ytr_eval;
  for (int64_t k : eval_train) ytr_eval.push_back(ytr[static_cast<size_t>(k)]);

  LogisticProbe probe;
  if (o.probe) probe = probe_encoder(*init.model, train_w, eval_train, ytr_eval, valid_w, yva, norm, o, rep);
  rep.head_from_probe = o.head_from_probe && o.probe;
  rep.distractor_mix = s.mix;
  rep.motor_mix = o.motor_mix;
  Finetuner ft(o, s, train_w, plan, norm, click_model(*init.model, o.seed, rep.head_from_probe ? &probe : nullptr),
               rep.pos_weight);
  init.model.reset();
  // Under MPI rank 0 reads the checkpoint and shares it (the other ranks need not see its files).
  int64_t start_epoch = 0;
  if (dist::is_root() && o.resume && std::filesystem::exists(o.out)) start_epoch = ft.resume(rep);
  dist::broadcast(&start_epoch, sizeof start_epoch);
  if (start_epoch > 0) ft.share_state();
  if (start_epoch >= s.epochs && !o.quiet)
    std::fprintf(stderr, "finetune-ast: %s has all %d epochs already: only its final evaluation runs\n", o.out.c_str(),
                 s.epochs);

  const auto t0 = std::chrono::steady_clock::now();
  const int64_t first_step = ft.step;
  // what summing the gradients cost (rank 0's view), for the user and bench/RESULTS.md
  auto report_reduction = [&] {
    if (!dist::active() || !dist::is_root() || o.quiet || ft.step <= first_step) return;
    const dist::CommStats c = dist::comm_stats();
    std::fprintf(stderr, "finetune-ast: %d ranks; gradients summed: %.1f MB per step, allreduce %.1f ms per step\n",
                 dist::size(), 4e-6 * double(ft.reducer.floats_per_reduce()),
                 1e3 * c.allreduce_seconds / double(ft.step - first_step));
  };
  std::optional<data::WindowOutputs> last_valid;  // the final epoch's validation pass is the final valid evaluation
  // The final evaluation's passes need the patch tokens only for the feature cache; every other
  // pass reads the logits alone.
  const nn::AstTokens final_tokens = o.features_out.empty() ? nn::AstTokens::Summary : nn::AstTokens::All;
  for (int epoch = int(start_epoch); epoch < s.epochs; ++epoch) {
    rep.epoch_loss.push_back(ft.train_epoch(epoch));
    const bool stop_here = o.stop_after_epochs > 0 && epoch + 1 - start_epoch >= o.stop_after_epochs && epoch + 1 < s.epochs;
    if ((epoch + 1) % o.valid_every == 0 || epoch + 1 == s.epochs || stop_here) {
      data::WindowOutputs vo = infer_windows(*ft.model, valid_w, norm, o.batch, "",
                                             epoch + 1 == s.epochs ? final_tokens : nn::AstTokens::Summary);
      const BinaryMetrics vm = binary_metrics(sigmoid_of(vo.logits), yva, o.threshold);
      rep.epoch_valid.push_back(vm);
      rep.epoch_valid_epochs.push_back(epoch + 1);
      last_valid = std::move(vo);
      if (!o.quiet)
        std::fprintf(stderr, "epoch %d/%d: loss %.4f, valid F1 %.4f, FN rate %.4f, FP rate %.4f\n", epoch + 1, s.epochs,
                     rep.epoch_loss.back(), vm.f1, vm.fn_rate, vm.fp_rate);
    } else {
      last_valid.reset();  // the final evaluation must see the final model
      if (!o.quiet) std::fprintf(stderr, "epoch %d/%d: loss %.4f\n", epoch + 1, s.epochs, rep.epoch_loss.back());
    }
    ft.save(epoch + 1, rep);
    if (stop_here) {
      rep.train_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      report_reduction();
      return rep;  // checkpoint written; --resume continues
    }
  }
  rep.train_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rep.windows_per_second = rep.train_seconds > 0 ? ft.trained_windows / rep.train_seconds : 0;
  report_reduction();

  // The final evaluation (the last epoch's validation pass is the validation one).
  data::WindowOutputs tro =
      infer_windows(*ft.model, train_w, eval_train, norm, o.batch, o.quiet ? "" : "evaluate train", final_tokens);
  const data::WindowOutputs vao =
      last_valid ? std::move(*last_valid)
                 : infer_windows(*ft.model, valid_w, norm, o.batch, o.quiet ? "" : "evaluate valid", final_tokens);
  const std::vector<float> ptr = sigmoid_of(tro.logits), pva = sigmoid_of(vao.logits);
  rep.train = binary_metrics(ptr, ytr_eval, o.threshold);
  rep.valid = binary_metrics(pva, yva, o.threshold);
  if (!plan.balanced) rep.train_latency = detection_latency(train_w, ptr, o.threshold);
  rep.valid_latency = detection_latency(valid_w, pva, o.threshold);
  rep.onset_steps = o.onset_steps;
  rep.contact_steps = o.contact_steps;
  if (!plan.balanced) rep.train_errors = error_profile(train_w, ptr, o.threshold, o.onset_steps, o.contact_steps);
  rep.valid_errors = error_profile(valid_w, pva, o.threshold, o.onset_steps, o.contact_steps);
  if (!dist::is_root()) return rep;  // rank 0 alone writes
  if (!o.features_out.empty()) write_features(o, reader, train_w, tro, valid_w, vao);
  write_text_atomic(s.report_path, rep.json());
  if (!o.quiet) std::fputs(rep.table().c_str(), stdout);
  return rep;
}

}  // namespace ipress::ast
