#include "ipress/diffusion/train.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "ipress/base/dist.h"
#include "ipress/base/interrupt.h"
#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"
#include "ipress/base/output_lock.h"
#include "ipress/base/threads.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/data/dataset.h"
#include "ipress/diffusion/ast_features.h"
#include "ipress/io/checkpoint.h"
#include "ipress/optim/adam.h"
#include "ipress/optim/data_parallel.h"
#include "ipress/optim/ema.h"
#include "ipress/optim/schedule.h"
#include "ipress/vision/crop.h"

namespace ipress::diffusion {
namespace {

struct LogRow {
  int64_t step;
  double loss, lr, val_loss;  // val_loss < 0: none
};

std::string loss_svg(const std::vector<LogRow>& rows) {
  const double w = 640, h = 360, m = 50;
  double lo = INFINITY, hi = -INFINITY;
  int64_t smax = 1;
  for (const auto& r : rows) {
    for (double v : {r.loss, r.val_loss})
      if (v > 0) {
        lo = std::min(lo, std::log10(v));
        hi = std::max(hi, std::log10(v));
      }
    smax = std::max(smax, r.step);
  }
  if (!(hi > lo)) {
    lo = (std::isfinite(lo) ? lo : 0) - 1;
    hi = lo + 2;
  }
  auto x = [&](int64_t s) { return m + (w - 2 * m) * double(s) / double(smax); };
  auto y = [&](double v) { return h - m - (h - 2 * m) * (std::log10(v) - lo) / (hi - lo); };
  std::ostringstream o;
  o << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\"" << h << "\">\n"
    << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    << "<text x=\"" << w / 2 << "\" y=\"20\" text-anchor=\"middle\" font-family=\"sans-serif\" font-size=\"14\">"
    << "denoising loss (log scale)</text>\n"
    << "<text x=\"" << w / 2 << "\" y=\"" << h - 10 << "\" text-anchor=\"middle\" font-family=\"sans-serif\" "
    << "font-size=\"12\">step (0 .. " << smax << ")</text>\n"
    << "<text x=\"5\" y=\"" << m << "\" font-family=\"sans-serif\" font-size=\"11\">" << std::pow(10.0, hi) << "</text>\n"
    << "<text x=\"5\" y=\"" << h - m << "\" font-family=\"sans-serif\" font-size=\"11\">" << std::pow(10.0, lo)
    << "</text>\n<line x1=\"" << m << "\" y1=\"" << h - m << "\" x2=\"" << w - m << "\" y2=\"" << h - m
    << "\" stroke=\"black\"/>\n<line x1=\"" << m << "\" y1=\"" << m << "\" x2=\"" << m << "\" y2=\"" << h - m
    << "\" stroke=\"black\"/>\n";
  for (int pass = 0; pass < 2; ++pass) {
    o << "<polyline fill=\"none\" stroke=\"" << (pass ? "#d62728" : "#1f77b4") << "\" points=\"";
    for (const auto& r : rows) {
      const double v = pass ? r.val_loss : r.loss;
      if (v > 0) o << x(r.step) << "," << y(v) << " ";
    }
    o << "\"/>\n";
  }
  o << "<text x=\"" << w - m << "\" y=\"" << m << "\" text-anchor=\"end\" fill=\"#1f77b4\" font-family=\"sans-serif\" "
    << "font-size=\"12\">train</text>\n<text x=\"" << w - m << "\" y=\"" << m + 15
    << "\" text-anchor=\"end\" fill=\"#d62728\" font-family=\"sans-serif\" font-size=\"12\">validation (EMA)</text>\n"
    << "</svg>\n";
  return o.str();
}

double validation_loss(DiffusionPolicy& policy, const DemoSet& demos, const SequenceSampler& sampler, int64_t batch,
                       uint64_t seed) {
  if (sampler.size() == 0) return -1;
  NoGradGuard no_grad;
  const bool was = policy.is_training();
  policy.eval();
  Generator gen(seed);
  double total = 0;
  int64_t count = 0;
  for (size_t start = 0; start < sampler.size(); start += size_t(batch)) {
    std::vector<size_t> idx;
    for (size_t i = start; i < std::min(sampler.size(), start + size_t(batch)); ++i) idx.push_back(i);
    const int64_t n = int64_t(idx.size());
    // Under MPI each rank takes its rows of the batch; a batch shorter than the job (the last one)
    // is computed whole on every rank, each counting its 1/size share.
    if (n >= dist::size()) {
      const dist::Slice mine = dist::block_of(n);
      const std::vector<size_t> rows(idx.begin() + mine.begin, idx.begin() + mine.end);
      total += double(policy.compute_loss(make_batch(demos, sampler, rows), gen, RowSlice{mine.begin, n}).item()) * double(n);
    } else {
      total += double(policy.compute_loss(make_batch(demos, sampler, idx), gen).item()) * double(n) / double(dist::size());
    }
    count += n;
  }
  policy.train(was);
  return optim::sum_over_ranks(total) / double(count);
}

}  // namespace

DemoSet load_demos(const std::string& path, const std::vector<std::string>& episodes, Strategy strategy,
                   const FeatureSource* features, const std::string& hint) {
  if (strategy_uses_features(strategy) && !features)
    throw Error("strategy " + strategy_name(strategy) + " needs " + hint + " (AST features per step)");
  data::DatasetReader reader(path);
  DemoSet d;
  d.low_dim = strategy_uses_button_state(strategy) ? 1 : strategy_uses_features(strategy) ? features->dim() : 0;
  for (const auto& name : episodes) {
    data::EpisodeRecord r = reader.load(name);
    const int64_t T = int64_t(r.actions.size());
    if (d.names.empty()) {
      d.height = r.image_height;
      d.width = r.image_width;
    } else if (d.height != r.image_height || d.width != r.image_width) {
      throw Error(path + ": episode " + name + " has images of another size than the first episode");
    }
    d.names.push_back(name);
    d.lengths.push_back(T);
    d.frames.push_back(std::move(r.wrist_rgb));
    std::vector<float> a;
    for (const auto& v : r.actions) a.insert(a.end(), v.begin(), v.end());
    d.actions.push_back(std::move(a));
    std::vector<float> low;
    for (int64_t t = 0; t < T; ++t) {
      if (strategy_uses_button_state(strategy)) low.push_back(float(r.button_state[t]));
      if (strategy_uses_features(strategy)) {
        auto f = features->features(name, t);
        if (int64_t(f.size()) != d.low_dim)
          throw Error("feature source: " + name + " step " + std::to_string(t) + " has " + std::to_string(f.size()) +
                      " features, expected " + std::to_string(d.low_dim));
        low.insert(low.end(), f.begin(), f.end());
      }
    }
    d.low.push_back(std::move(low));
  }
  return d;
}

PolicyBatch make_batch(const DemoSet& d, const SequenceSampler& s, const std::vector<size_t>& windows) {
  const auto& h = s.options();
  const int64_t b = int64_t(windows.size()), to = h.n_obs_steps, T = h.horizon, px = d.height * d.width * 3;
  std::vector<uint8_t> frames(size_t(b * to * px));
  std::vector<float> low(size_t(b * to * d.low_dim)), act(size_t(b * T * d.action_dim));
  for (int64_t i = 0; i < b; ++i) {
    const auto& w = s.window(windows[i]);
    for (int64_t k = 0; k < T; ++k) {
      const int64_t t = s.step(windows[i], k);
      std::copy_n(d.actions[w.episode].begin() + t * d.action_dim, d.action_dim, act.begin() + (i * T + k) * d.action_dim);
      if (k < to) {
        std::copy_n(d.frames[w.episode].begin() + t * px, px, frames.begin() + (i * to + k) * px);
        std::copy_n(d.low[w.episode].begin() + t * d.low_dim, d.low_dim, low.begin() + (i * to + k) * d.low_dim);
      }
    }
  }
  PolicyBatch batch;
  batch.images = vision::frames_to_tensor(frames.data(), b * to, d.height, d.width);
  if (d.low_dim > 0) batch.low_dim = from_vector(low, {b, to, d.low_dim});
  batch.actions = from_vector(act, {b, T, d.action_dim});
  return batch;
}

namespace {

void check_options(const TrainOptions& o) {
  if (o.steps <= 0 || o.batch_size <= 0) throw Error("train-policy: --steps and --batch must be positive");
  if (!(o.lr > 0) || !std::isfinite(o.lr) || o.warmup_steps < 0)
    throw Error("train-policy: --lr must be a positive number and --warmup-steps >= 0");
  if (o.out_path.empty()) throw Error("train-policy: --out is required");
  if (o.crop_fraction != 0 && !(o.crop_fraction > 0 && o.crop_fraction <= 1))
    throw Error("train-policy: --crop-fraction must be in (0, 1], got " + std::to_string(o.crop_fraction));
  if (o.keypoint_temperature != 0 && (!(o.keypoint_temperature > 0) || !std::isfinite(o.keypoint_temperature)))
    throw Error("train-policy: --keypoint-temperature must be a positive number, got " +
                std::to_string(o.keypoint_temperature));
  if (o.low_dim_embed < 0) throw Error("train-policy: --low-dim-embed must be >= 0, got " + std::to_string(o.low_dim_embed));
  if (o.ast_pooling != nn::AstPooling::Cls && ast_feature_kind(o.strategy) != AstFeatureKind::Embedding)
    throw Error(std::string("train-policy: --ast-pooling ") + nn::ast_pooling_name(o.ast_pooling) +
                " applies to the embedding strategies (generic-embedding, deep-fusion-embedding), not " +
                strategy_name(o.strategy));
}

// The preset's policy for these demonstrations with the options' overrides.
PolicyConfig policy_config(const TrainOptions& o, const DemoSet& train) {
  PolicyConfig cfg = preset_config(o.preset, o.strategy, train.height, train.width, train.low_dim);
  if (!o.encoder.empty()) cfg.encoder = o.encoder;
  if (!o.down_dims.empty()) cfg.down_dims = o.down_dims;
  if (o.step_embed_dim > 0) cfg.step_embed_dim = o.step_embed_dim;
  if (o.crop_fraction != 0) {
    auto side = [&](int64_t n) {
      return o.crop_fraction == 1 ? n : std::max<int64_t>(2, int64_t(o.crop_fraction * double(n)) / 2 * 2);
    };
    cfg.crop_height = side(train.height);
    cfg.crop_width = side(train.width);
  }
  if (o.keypoint_temperature != 0) cfg.keypoint_temperature = o.keypoint_temperature;
  cfg.low_dim_embed = o.low_dim_embed;
  cfg.ast_pooling = o.ast_pooling;
  if (o.features) cfg.feature_hash = o.features->hash();
  else if (!o.ast_hash.empty()) cfg.feature_hash = o.ast_hash;
  return cfg;
}

// One training run: the policy, its EMA copy, the optimiser and the log, step by step.
// Until the last step, the EMA weights go to one of two slots (<out>.ema-a / .ema-b.safetensors),
// never to out_path: an interrupted run leaves no file at out_path that looks like a finished
// policy. The train state (raw weights, AdamW, step) is written last and names the slot that holds
// the EMA weights of its step; the next checkpoint writes the other slot. So a kill at any moment
// leaves a train state whose EMA weights and log are of its own step.
class Trainer {
 public:
  Trainer(const TrainOptions& o, const DemoSet& train, const DemoSet& valid, const PolicyConfig& cfg,
          Generator&& init_gen)
      : o_(o), train_(train), valid_(valid), cfg_(cfg), init_gen_(std::move(init_gen)),
        sampler_(train.lengths, cfg.horizons, o.pad_after), val_sampler_(valid.lengths, cfg.horizons, o.pad_after),
        policy_(cfg, init_gen_), ema_policy_(cfg, init_gen_),
        opt_(policy_.parameters(), {o.lr, 0.95, 0.999, 1e-8, 1e-6}), reducer_(policy_.parameters()), ema_(ema_policy_),
        schedule_(o.lr, std::min(o.warmup_steps, o.steps), o.steps),
        train_state_(o.out_path + ".train.safetensors") {
    if (sampler_.size() == 0)
      throw Error(o.data_path + ": episodes too short for horizon " + std::to_string(cfg.horizons.horizon));
    fit_normalizers();
    policy_.set_color_jitter(o.color_jitter ? vision::policy_color_jitter() : vision::ColorJitterOptions{});
    ema_policy_.load_state_dict(policy_.state_dict());
    ema_policy_.eval();
    optim::check_same_start(policy_, "train-policy");
  }

  /// Under MPI: rank 0's state (after its resume()) onto every rank, which then trains on from it.
  void share_state() {
    if (!dist::active()) return;
    optim::broadcast_module(policy_);
    optim::broadcast_module(ema_policy_);
    optim::broadcast_optimizer(opt_);
    int64_t ints[3] = {step_, acc_n_, ema_slot_};
    dist::broadcast(ints, sizeof ints);
    step_ = ints[0], acc_n_ = ints[1], ema_slot_ = int(ints[2]);
    dist::broadcast(&acc_, sizeof acc_);
    ema_.set_optimization_step(step_);
    optim::check_same_start(policy_, "train-policy --resume");
  }

  /// Continues from train_state (weights, optimiser, step), the EMA weights and the log.
  void resume() {
    const io::CheckpointMeta state = io::load_checkpoint(train_state_, policy_, kPolicyModelType, cfg_.to_json(), &opt_);
    step_ = state.step;
    io::load_checkpoint(ema_path_of(state), ema_policy_, kPolicyModelType, cfg_.to_json());
    ema_slot_ = state.extra.count("ema_weights") && state.extra.at("ema_weights") == "ema-a" ? 1 : 0;
    // the loss of the steps since the last log row (a state saved on a stop request between rows)
    if (state.extra.count("log.acc_n")) {
      acc_ = std::stod(state.extra.at("log.acc"));
      acc_n_ = std::stoll(state.extra.at("log.acc_n"));
    }
    ema_.set_optimization_step(step_);
    std::ifstream log(o_.out_path + ".log.jsonl");
    for (std::string line; std::getline(log, line);) {
      const auto j = nlohmann::json::parse(line);
      if (j.at("step").get<int64_t>() > step_) break;
      rows_.push_back({j.at("step").get<int64_t>(), j.at("loss").get<double>(), j.at("lr").get<double>(),
                       j.contains("val_loss") ? j.at("val_loss").get<double>() : -1.0});
    }
  }

  /// True once resume() found the training finished (every step done, the policy written).
  bool finished() const { return step_ >= o_.steps && dist::is_root() && std::filesystem::exists(o_.out_path); }
  /// The result of the finished training, from its log.
  TrainResult logged_result() const {
    TrainResult r;
    r.steps_done = step_;
    if (!rows_.empty()) r.first_loss = rows_.front().loss, r.last_loss = rows_.back().loss;
    for (const auto& row : rows_)
      if (row.val_loss >= 0) r.val_loss = row.val_loss;
    return r;
  }

  /// Trains until step `stop`, logging and checkpointing on the way.
  TrainResult train_until(int64_t stop) {
    TrainResult result;
    ProgressBar bar("train-policy", o_.steps, "steps", o_.progress);
    bar.advance(step_, false);
    policy_.train();
    bool first_logged = false;
    const auto started = std::chrono::steady_clock::now();
    const int64_t first_step = step_;
    reduce_before_ = dist::comm_stats();
    while (step_ < stop) {
      const double loss = train_step();
      acc_ += loss;
      ++acc_n_;
      bar.advance();
      const bool val_now = o_.val_every > 0 && step_ % o_.val_every == 0;
      if (step_ % std::max<int64_t>(1, o_.log_every) == 0 || step_ == stop || val_now) {
        LogRow r{step_, acc_ / double(acc_n_), schedule_.lr(step_ - 1), -1};
        if (val_now || step_ == stop) r.val_loss = validation_loss(ema_policy_, valid_, val_sampler_, o_.batch_size, o_.seed);
        if (!first_logged) result.first_loss = r.loss;
        first_logged = true;
        result.last_loss = r.loss;
        if (r.val_loss >= 0) result.val_loss = r.val_loss;
        rows_.push_back(r);
        acc_ = 0;
        acc_n_ = 0;
      }
      if (o_.checkpoint_every > 0 && step_ % o_.checkpoint_every == 0 && step_ < o_.steps) save();
      // every rank stops at the same step (a signal reaches the ranks at different times)
      if (dist::agree_on_stop() && step_ < o_.steps) {
        save();
        bar.finish("stopped");
        throw_if_stop_requested("train-policy", "at step " + std::to_string(step_) + " of " + std::to_string(o_.steps),
                                "its state is saved: rerun with --resume to continue");
      }
    }
    save();
    char extra[160];
    std::snprintf(extra, sizeof extra, "loss %.4g", result.last_loss);
    bar.finish(extra);
    if (dist::active() && dist::is_root())
      report_reduction(std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count(), step_ - first_step);
    result.steps_done = step_;
    return result;
  }

 private:
  void fit_normalizers() {
    std::vector<float> a, l;
    for (const auto& v : train_.actions) a.insert(a.end(), v.begin(), v.end());
    for (const auto& v : train_.low) l.insert(l.end(), v.begin(), v.end());
    const int64_t rows = int64_t(a.size()) / train_.action_dim;
    policy_.set_normalizers(LinearNormalizer::fit(a.data(), rows, train_.action_dim),
                            train_.low_dim > 0 ? LinearNormalizer::fit(l.data(), rows, train_.low_dim) : LinearNormalizer());
  }

  // One optimiser step; returns its loss. One random stream per step: a resumed run draws what
  // an uninterrupted one would.
  double train_step() {
    Generator gen = Generator::derive(o_.seed, uint64_t(1000 + step_));
    std::vector<size_t> idx(size_t(o_.batch_size));
    for (auto& i : idx) i = size_t(gen.uniform_int(sampler_.size()));
    opt_.set_lr(schedule_.lr(step_));
    opt_.zero_grad();
    // Under MPI this rank's rows of the batch, with the whole batch's draws (RowSlice), their
    // gradients summed over the ranks before the step every rank takes.
    const dist::Slice mine = dist::block_of(o_.batch_size);
    const std::vector<size_t> rows(idx.begin() + mine.begin, idx.begin() + mine.end);
    Tensor loss = policy_.compute_loss(make_batch(train_, sampler_, rows), gen, RowSlice{mine.begin, o_.batch_size});
    loss.backward();
    reducer_.reduce();
    opt_.step();
    ema_.step(policy_);
    ++step_;
    return optim::sum_over_ranks(double(loss.item()));
  }

  // What summing the gradients cost (rank 0's view), for the user and bench/RESULTS.md.
  void report_reduction(double seconds, int64_t steps) const {
    if (steps <= 0) return;
    const dist::CommStats now = dist::comm_stats();
    const double reduce_s = now.allreduce_seconds - reduce_before_.allreduce_seconds;
    const double wait_s = now.wait_seconds - reduce_before_.wait_seconds;
    std::fprintf(stderr,
                 "train-policy: %d ranks, %.2f steps/s; gradients summed: %.1f MB per step, allreduce %.1f ms per step "
                 "(%.1f %% of the step)%s\n",
                 dist::size(), double(steps) / seconds, 4e-6 * double(reducer_.floats_per_reduce()),
                 1e3 * reduce_s / double(steps), 100 * reduce_s / seconds,
                 wait_s > 0 ? (", waiting for the slowest rank " + std::to_string(int(std::lround(1e3 * wait_s / double(steps)))) +
                               " ms per step").c_str() : "");
  }

  // Where the EMA weights of a train state's step are: the slot it names, or out_path once
  // finished; states written before the slots existed used one partial file (or out_path).
  std::string ema_path_of(const io::CheckpointMeta& state) const {
    const auto it = state.extra.find("ema_weights");
    if (it == state.extra.end()) {
      const std::string legacy = o_.out_path + ".ema-partial.safetensors";
      return std::filesystem::exists(legacy) ? legacy : o_.out_path;
    }
    if (it->second == "final") return o_.out_path;
    if (it->second != "ema-a" && it->second != "ema-b")
      throw Error(train_state_ + ": ema_weights '" + it->second + "' is none of ema-a, ema-b, final");
    return o_.out_path + "." + it->second + ".safetensors";
  }

  // The EMA weights (at out_path once finished, else into the free slot), the log, then the raw
  // weights with the optimiser and the name of the EMA file (the commit point).
  void save() {
    if (!dist::is_root()) {  // rank 0 alone writes
      ema_slot_ = 1 - ema_slot_;
      return;
    }
    io::CheckpointMeta meta;
    meta.model_type = kPolicyModelType;
    meta.model_config = cfg_.to_json();
    meta.step = step_;
    // The thread count as resolved (--threads 0 means all cores): with the seed it fixes the weights.
    meta.extra = {{"strategy", strategy_name(cfg_.strategy)}, {"preset", cfg_.preset}, {"ast_hash", cfg_.feature_hash},
                  {"data", o_.data_path}, {"weights", "ema"}, {"seed", std::to_string(o_.seed)},
                  {"batch", std::to_string(o_.batch_size)}, {"threads", std::to_string(num_threads())},
                  {"pad_after", std::to_string(sampler_.pad_after())}};
    if (dist::active()) meta.extra["ranks"] = std::to_string(dist::size());  // with threads, fixes the float sums
    if (!o_.ast_path.empty()) {
      meta.extra[kAstPathKey] = o_.ast_path;
      meta.extra[kAstTaskKey] = o_.ast_task;
    }
    const bool finished = step_ >= o_.steps;
    const char* slot = ema_slot_ == 0 ? "ema-a" : "ema-b";
    const std::string slot_path = o_.out_path + "." + slot + ".safetensors";
    io::save_checkpoint(finished ? o_.out_path : slot_path, ema_policy_, meta);
    std::string text;
    for (const auto& r : rows_) {
      nlohmann::json j = {{"step", r.step}, {"loss", r.loss}, {"lr", r.lr}};
      if (r.val_loss >= 0) j["val_loss"] = r.val_loss;
      text += j.dump() + "\n";
    }
    write_text_atomic(o_.out_path + ".log.jsonl", text);
    write_text_atomic(o_.out_path + ".loss.svg", loss_svg(rows_));
    meta.extra["weights"] = "raw";
    meta.extra["ema_weights"] = finished ? "final" : slot;
    if (acc_n_ > 0) {
      char acc[40];
      std::snprintf(acc, sizeof acc, "%.17g", acc_);
      meta.extra["log.acc"] = acc;
      meta.extra["log.acc_n"] = std::to_string(acc_n_);
    }
    io::save_checkpoint(train_state_, policy_, meta, &opt_);
    ema_slot_ = 1 - ema_slot_;
    if (finished) {
      std::error_code ec;
      for (const char* s : {"ema-a", "ema-b", "ema-partial"})
        std::filesystem::remove(o_.out_path + "." + s + ".safetensors", ec);
    }
  }

  const TrainOptions& o_;
  const DemoSet& train_;
  const DemoSet& valid_;
  PolicyConfig cfg_;
  Generator init_gen_;
  SequenceSampler sampler_, val_sampler_;
  DiffusionPolicy policy_, ema_policy_;
  optim::AdamW opt_;
  optim::GradientReducer reducer_;
  dist::CommStats reduce_before_;
  optim::EmaModel ema_;
  const optim::CosineWarmupSchedule schedule_;
  const std::string train_state_;
  int ema_slot_ = 0;  // 0: the next checkpoint writes ema-a, 1: ema-b
  double acc_ = 0;    // loss summed over the steps since the last log row
  int64_t acc_n_ = 0;
  int64_t step_ = 0;
  std::vector<LogRow> rows_;
};

}  // namespace

TrainResult train_policy(const TrainOptions& o) {
  check_options(o);
  if (o.batch_size < dist::size())
    throw Error("train-policy: --batch " + std::to_string(o.batch_size) + " is smaller than the " +
                std::to_string(dist::size()) + " ranks of the job (each rank takes at least one sample of every batch)");
  std::optional<OutputLock> lock;  // one writer per output: rank 0 of a job
  if (dist::is_root()) lock.emplace(o.out_path, "train-policy");
  const ThreadCountScope thread_scope(o.threads);
  // The whole schema first (shapes against num_samples, no NaN or inf): a dataset from elsewhere
  // with an image stack shorter than its actions, or NaN actions, trained before.
  data::validate_dataset(o.data_path);
  data::DatasetReader reader(o.data_path);
  std::vector<std::string> train_eps = reader.mask("train"), valid_eps = reader.mask("valid");
  if (train_eps.empty()) train_eps = reader.episodes();
  if (train_eps.empty()) throw Error(o.data_path + ": no episodes to train on");
  const DemoSet train = load_demos(o.data_path, train_eps, o.strategy, o.features, o.feature_hint);
  const DemoSet valid = valid_eps.empty() ? DemoSet{} : load_demos(o.data_path, valid_eps, o.strategy, o.features, o.feature_hint);
  Trainer trainer(o, train, valid, policy_config(o, train), Generator::derive(o.seed, 0));
  // --resume of a run killed before its first checkpoint: nothing to resume, so it starts over.
  // Under MPI rank 0 reads the state and shares it (the other ranks need not see its files).
  int64_t resume = o.resume && std::filesystem::exists(o.out_path + ".train.safetensors") ? 1 : 0;
  dist::broadcast(&resume, sizeof resume);
  if (o.resume && !resume)
    std::fprintf(stderr, "train-policy: no %s.train.safetensors to resume from: training from the start\n",
                 o.out_path.c_str());
  else if (resume) {
    if (dist::is_root()) trainer.resume();
    trainer.share_state();
    int64_t finished = trainer.finished() ? 1 : 0;
    dist::broadcast(&finished, sizeof finished);
    if (finished) {
      std::fprintf(stderr, "train-policy: %s is trained to %lld steps already: nothing to do\n", o.out_path.c_str(),
                   static_cast<long long>(o.steps));
      return trainer.logged_result();
    }
  }
  return trainer.train_until(o.stop_after > 0 ? std::min(o.steps, o.stop_after) : o.steps);
}

}  // namespace ipress::diffusion
