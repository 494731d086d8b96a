// Generic AST pretraining on the procedural corpus / a folder, or HF import (ast/ast_pretrain.h).
#include "ipress/ast/ast_pretrain.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>

#include "ipress/ast/click_detector.h"
#include "ipress/ast/corpus.h"
#include "ipress/audio/ast_input.h"
#include "ipress/audio/fbank.h"
#include "ipress/base/dist.h"
#include "ipress/base/interrupt.h"
#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"
#include "ipress/base/metrics.h"
#include "ipress/base/progress.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/io/ast_import.h"
#include "ipress/io/checkpoint.h"
#include "ipress/io/safetensors.h"
#include "ipress/optim/adam.h"
#include "ipress/optim/data_parallel.h"
#include "ipress/optim/schedule.h"

namespace ipress::ast {

namespace {

std::string default_report(const std::string& out, const std::string& report) {
  if (!report.empty()) return report;
  std::filesystem::path p(out);
  return (p.parent_path() / (p.stem().string() + ".json")).string();
}

constexpr int kWin = 298 * 128;

}  // namespace


std::string PretrainReport::json() const {
  nlohmann::json j;
  j["preset"] = preset;
  j["source"] = source;
  j["classes"] = classes;
  j["steps"] = steps;
  j["loss"] = loss;
  j["heldout_accuracy"] = accuracy;
  j["mix_probability"] = mix_probability;
  if (mixture_clips > 0) j["heldout_mixture_map"] = {{"map", mixture_map}, {"clips", mixture_clips}};
  nlohmann::json pc = nlohmann::json::object();
  for (size_t c = 0; c < class_accuracy.size(); ++c)
    pc[classes[c]] = {{"accuracy", class_accuracy[c]}, {"n", class_count[c]}};
  j["heldout_per_class"] = pc;
  j["seconds"] = seconds;
  return j.dump(2) + "\n";
}

namespace {

// --import-hf: the Hugging Face checkpoint converted, its classes named.
PretrainReport import_hf_checkpoint(const PretrainOptions& o, PretrainReport rep) {
  // the architecture from the checkpoint's config.json (HF layout), else the preset's
  nn::AstConfig cfg;
  std::vector<std::string> names;
  const bool from_config = io::hf_model_config(o.import_hf, 298, 128, cfg, &names);
  if (!from_config) {
    const io::SafetensorsFile f = io::read_safetensors(o.import_hf);
    int64_t classes = 527;
    if (f.contains("classifier.dense.weight")) {
      const auto& shape = f.at("classifier.dense.weight").shape;
      if (shape.size() != 2 || shape[0] < 1)
        throw Error(o.import_hf + ": classifier.dense.weight is not a (classes, hidden) matrix");
      classes = shape[0];
    }
    cfg = nn::ast_preset(o.preset, 298, 128, classes);
  }
  Generator gen(o.seed);
  // config.json sizes the model before the weights are checked against it: build within what
  // the weights file could fill.
  const auto built = io::build_checkpoint_model(o.import_hf, [&] { return std::make_shared<nn::AST>(cfg, gen); });
  nn::AST& model = *built;
  io::AstImportOptions io_opt;
  io_opt.head_seed = o.seed;
  io::AstImportReport ir = io::load_hf_ast(model, o.import_hf, io_opt);
  rep.source = o.import_hf;
  rep.classes = names;
  for (int64_t c = static_cast<int64_t>(rep.classes.size()); c < cfg.num_classes; ++c)
    rep.classes.push_back("class_" + std::to_string(c));
  if (!dist::is_root()) return rep;  // rank 0 alone writes
  save_ast_checkpoint(o.out, model, audio::NormStats{}, "generic", rep.classes, 0,
                      {{"pretrain.source", "hf-import"},
                       {"pretrain.position_embeddings_adapted", ir.position_embeddings_adapted ? "1" : "0"},
                       {"pretrain.new_head", ir.new_head ? "1" : "0"}});
  return rep;
}

void check_training_options(const PretrainOptions& o) {
  if (o.steps <= 0 || o.batch <= 0) throw Error("pretrain-ast: --steps and --batch must be positive");
  if (o.batch < dist::size())
    throw Error("pretrain-ast: --batch " + std::to_string(o.batch) + " is smaller than the " + std::to_string(dist::size()) +
                " ranks of the job (each rank takes at least one clip of every batch)");
  if (o.valid_per_class <= 0) throw Error("pretrain-ast: valid_per_class must be positive");
  if (o.freq_mask < -1 || o.freq_mask > 128 || o.time_mask < -1 || o.time_mask > 298)
    throw Error("pretrain-ast: --freq-mask must be in [0, 128] and --time-mask in [0, 298] (-1: the corpus's default), got " +
                std::to_string(o.freq_mask) + " and " + std::to_string(o.time_mask));
  if (!(o.mix_probability >= 0 && o.mix_probability <= 1))
    throw Error("pretrain-ast: --mix must be in [0, 1], got " + std::to_string(o.mix_probability));
}

// What the encoder learns from: a folder of labelled recordings (every 5th file of a class held
// out) or the procedural corpus (single clips, or multi-label mixtures).
struct TrainingCorpus {
  bool folder = false, mixtures = false;
  FolderCorpus fc;
  std::vector<size_t> train_idx, valid_idx;
  CorpusOptions copt;
  int freq_mask = 0, time_mask = 0;  // SpecAugment as resolved
  int64_t classes = 0;
  audio::Fbank fb{audio::FbankConfig{}};
  std::vector<float> features(const std::vector<float>& clip) const { return fb.compute(clip); }
};

void open_corpus(const PretrainOptions& o, TrainingCorpus& c, PretrainReport& rep) {
  c.folder = !o.from_folder.empty();
  c.freq_mask = o.freq_mask >= 0 ? o.freq_mask : c.folder ? 48 : 0;
  c.time_mask = o.time_mask >= 0 ? o.time_mask : c.folder ? 56 : 0;
  c.copt.seed = o.seed;
  c.copt.mix_probability = o.mix_probability;
  c.mixtures = !c.folder && o.mix_probability > 0;
  rep.mix_probability = c.mixtures ? o.mix_probability : 0;
  if (c.folder) {
    c.fc = load_folder_corpus(o.from_folder);
    rep.classes = c.fc.classes;
    rep.source = o.from_folder;
    std::vector<int> seen(c.fc.classes.size(), 0);
    for (size_t i = 0; i < c.fc.clips.size(); ++i) {
      const int n = seen[static_cast<size_t>(c.fc.labels[i])]++;
      (n % 5 == 4 ? c.valid_idx : c.train_idx).push_back(i);
    }
    if (c.train_idx.empty() || c.valid_idx.empty())
      throw Error(o.from_folder + ": too few files for a held-out split (every 5th file of a class is held out)");
  } else {
    rep.classes = corpus_classes();
    rep.source = "procedural";
  }
  c.classes = static_cast<int64_t>(rep.classes.size());
}

// The held-out clips [begin, end) of n this rank evaluates: a block of whole batches, the batches
// of one process (base/dist.h; one process: all of them).
dist::Slice held_out_block(int64_t n, int batch) {
  const dist::Slice b = dist::block_of((n + batch - 1) / batch);
  return {std::min(n, b.begin * batch), std::min(n, b.end * batch)};
}

// Held-out windows (raw log-mel) and labels; the windows only for the clips of held_out_block.
void held_out_windows(const TrainingCorpus& c, const PretrainOptions& o, std::vector<std::vector<float>>& vfeat,
                      std::vector<int64_t>& vlab) {
  const int64_t nc = c.classes;
  if (c.folder) {
    const dist::Slice mine = held_out_block(static_cast<int64_t>(c.valid_idx.size()), o.batch);
    vfeat.resize(c.valid_idx.size());
    for (size_t k = 0; k < c.valid_idx.size(); ++k) {
      const size_t i = c.valid_idx[k];
      if (int64_t(k) >= mine.begin && int64_t(k) < mine.end) vfeat[k] = c.features(c.fc.clips[i]);
      vlab.push_back(c.fc.labels[i]);
    }
    return;
  }
  CorpusOptions vopt = c.copt;
  vopt.seed = o.seed + 1;
  vfeat.resize(static_cast<size_t>(nc * o.valid_per_class));
  for (int64_t k = 0; k < nc; ++k)
    for (int j = 0; j < o.valid_per_class; ++j) vlab.push_back(k);
  const dist::Slice mine = held_out_block(nc * o.valid_per_class, o.batch);
#pragma omp parallel for schedule(dynamic) num_threads(num_threads())
  for (int64_t i = mine.begin; i < mine.end; ++i) {
    const int64_t k = i / o.valid_per_class, j = i % o.valid_per_class;
    vfeat[static_cast<size_t>(i)] =
        c.features(synthesize(static_cast<int>(k), vopt.seed, static_cast<uint64_t>(k * 100000 + j), vopt));
  }
}

// Normalisation statistics from a training sample (2 clips per class or up to 64 files).
audio::NormStats training_norm(const TrainingCorpus& c) {
  std::vector<std::vector<float>> sample;
  if (c.folder) {
    for (size_t i = 0; i < c.train_idx.size() && i < 64; ++i) sample.push_back(c.features(c.fc.clips[c.train_idx[i]]));
  } else {
    sample.resize(static_cast<size_t>(2 * c.classes));
#pragma omp parallel for schedule(dynamic) num_threads(num_threads())
    for (int64_t k = 0; k < 2 * c.classes; ++k) sample[static_cast<size_t>(k)] = c.features(corpus_clip(k, c.copt));
  }
  return audio::compute_norm_stats(sample);
}

// The training loop: o.steps batches of o.batch clips; rep.loss gets the mean loss of every tenth.
void train_encoder(nn::AST& model, const TrainingCorpus& c, const PretrainOptions& o, const audio::NormStats& norm,
                   PretrainReport& rep) {
  const int64_t nc = c.classes;
  optim::AdamWOptions aopt;
  aopt.lr = o.lr;
  optim::AdamW opt(model.parameters(), aopt);
  optim::GradientReducer reducer(model.parameters());
  optim::check_same_start(model, "pretrain-ast");
  optim::CosineWarmupSchedule sched(o.lr, o.steps / 10, o.steps);
  Generator aug = Generator::derive(o.seed, 8);
  std::vector<size_t> order = c.train_idx;
  size_t cursor = order.size();
  int64_t epoch = 0;
  ProgressBar bar("pretrain-ast", o.steps * o.batch, "clips", o.quiet ? ProgressBar::Mode::Quiet : ProgressBar::Mode::Auto);
  const int64_t chunk = std::max<int64_t>(1, o.steps / 10);
  double chunk_loss = 0;
  int64_t chunk_n = 0;
  model.train();
  for (int64_t s = 0; s < o.steps; ++s) {
    throw_if_stop_requested("pretrain-ast", "at step " + std::to_string(s) + " of " + std::to_string(o.steps),
                            "pretraining has no checkpoints: rerun to start again");
    std::vector<int64_t> y(static_cast<size_t>(o.batch));
    std::vector<size_t> picked(static_cast<size_t>(o.batch));
    for (int i = 0; i < o.batch; ++i) {
      if (c.folder) {
        if (cursor >= order.size()) {
          Generator sh = Generator::derive(o.seed, 100 + static_cast<uint64_t>(epoch++));
          for (size_t j = order.size() - 1; j > 0; --j) std::swap(order[j], order[sh.uniform_int(j + 1)]);
          cursor = 0;
        }
        picked[static_cast<size_t>(i)] = order[cursor++];
        y[static_cast<size_t>(i)] = c.fc.labels[picked[static_cast<size_t>(i)]];
      } else {
        y[static_cast<size_t>(i)] = (s * o.batch + i) % nc;
      }
    }
    // The clips' synthesis and fbank in parallel (clip k has its own generator, so the result does
    // not depend on the thread count), then the augmentation in order from its one stream. Under
    // MPI a rank makes only its rows of the batch, draws the whole batch's augmentation in order,
    // and weights its loss by its share; the gradients are summed over the ranks.
    const dist::Slice mine = dist::block_of(o.batch);
    const int64_t rows = mine.count();
    Tensor x = empty(Shape{rows, 298, 128});
    std::vector<std::vector<float>> feats(static_cast<size_t>(o.batch));
    Tensor multi_hot = c.mixtures ? zeros(Shape{rows, nc}) : Tensor();
#pragma omp parallel for schedule(dynamic) num_threads(num_threads())
    for (int i = int(mine.begin); i < int(mine.end); ++i) {
      const int64_t k = s * o.batch + i;
      if (c.folder) {
        feats[static_cast<size_t>(i)] = c.features(c.fc.clips[picked[static_cast<size_t>(i)]]);
      } else if (c.mixtures) {
        const MixedClip m = corpus_mixture(k, c.copt);
        feats[static_cast<size_t>(i)] = c.features(m.samples);
        for (int l : m.labels) multi_hot.data()[(i - mine.begin) * nc + l] = 1.0f;
      } else {
        feats[static_cast<size_t>(i)] = c.features(corpus_clip(k, c.copt));
      }
    }
    for (int i = 0; i < o.batch; ++i) {
      std::vector<float>& f = feats[static_cast<size_t>(i)];
      if (i < mine.begin || i >= mine.end) {  // another rank's clip: only its draws
        f.assign(static_cast<size_t>(kWin), 0.0f);
        if (c.freq_mask > 0 || c.time_mask > 0) audio::spec_augment(f, 128, c.freq_mask, c.time_mask, aug);
        continue;
      }
      if (c.freq_mask > 0 || c.time_mask > 0) audio::spec_augment(f, 128, c.freq_mask, c.time_mask, aug);
      audio::normalise(f, norm);
      std::copy(f.begin(), f.end(), x.data() + static_cast<int64_t>(i - mine.begin) * kWin);
    }
    opt.set_lr(sched.lr(s));
    opt.zero_grad();
    // the loss reads the logits alone: the last layer for the summary tokens (the same bits)
    Tensor logits = model.forward(x, nn::AstTokens::Summary).logits;
    const std::vector<int64_t> y_mine(y.begin() + mine.begin, y.begin() + mine.end);
    Tensor loss = c.mixtures ? bce_with_logits(logits, multi_hot) : cross_entropy(logits, y_mine);
    if (dist::active()) loss = mul(loss, float(double(rows) / double(o.batch)));
    loss.backward();
    reducer.reduce();
    opt.step();
    chunk_loss += optim::sum_over_ranks(loss.item());
    ++chunk_n;
    if (chunk_n == chunk || s + 1 == o.steps) {
      rep.loss.push_back(chunk_loss / chunk_n);
      chunk_loss = 0;
      chunk_n = 0;
    }
    bar.advance(o.batch);
  }
  bar.finish();
  rep.steps = o.steps;
}

// Held-out accuracy, overall and per class (eval mode, no tape).
void held_out_accuracy(nn::AST& model, const std::vector<std::vector<float>>& vfeat, const std::vector<int64_t>& vlab,
                       int64_t nc, int batch, const audio::NormStats& norm, PretrainReport& rep) {
  NoGradGuard ng;
  // per class: clips, then correct ones (summed over the ranks, each with its block of batches)
  std::vector<int64_t> counts(static_cast<size_t>(2 * nc), 0);
  const dist::Slice mine = held_out_block(static_cast<int64_t>(vfeat.size()), batch);
  for (size_t k0 = size_t(mine.begin); k0 < size_t(mine.end); k0 += static_cast<size_t>(batch)) {
    const int64_t b = std::min<int64_t>(batch, mine.end - static_cast<int64_t>(k0));
    Tensor x = empty(Shape{b, 298, 128});
    for (int64_t i = 0; i < b; ++i) {
      std::vector<float> f = vfeat[k0 + static_cast<size_t>(i)];
      audio::normalise(f, norm);
      std::copy(f.begin(), f.end(), x.data() + i * kWin);
    }
    Tensor logits = model.forward(x, nn::AstTokens::Summary).logits;
    const float* l = logits.data();
    for (int64_t i = 0; i < b; ++i) {
      const int64_t pred = std::max_element(l + i * nc, l + (i + 1) * nc) - (l + i * nc);
      const int64_t t = vlab[k0 + static_cast<size_t>(i)];
      counts[static_cast<size_t>(t)] += 1;
      if (pred == t) counts[static_cast<size_t>(nc + t)] += 1;
    }
  }
  dist::allreduce_sum(counts.data(), 2 * nc);
  rep.class_accuracy.assign(static_cast<size_t>(nc), 0.0);
  rep.class_count.assign(static_cast<size_t>(nc), 0);
  int64_t correct = 0;
  for (int64_t c = 0; c < nc; ++c) {
    rep.class_count[static_cast<size_t>(c)] = counts[static_cast<size_t>(c)];
    rep.class_accuracy[static_cast<size_t>(c)] = static_cast<double>(counts[static_cast<size_t>(nc + c)]);
    correct += counts[static_cast<size_t>(nc + c)];
  }
  for (int64_t c = 0; c < nc; ++c)
    if (rep.class_count[static_cast<size_t>(c)] > 0) rep.class_accuracy[static_cast<size_t>(c)] /= rep.class_count[static_cast<size_t>(c)];
  rep.accuracy = static_cast<double>(correct) / static_cast<double>(vfeat.size());
}

// Held-out mixtures (seed + 1, streams apart from the single clips'): AudioSet's metric, the mean
// over classes of the average precision of the class's scores.
void held_out_mixture_map(nn::AST& model, const TrainingCorpus& c, const PretrainOptions& o, const audio::NormStats& norm,
                          PretrainReport& rep) {
  NoGradGuard ng;
  const int64_t nc = c.classes;
  CorpusOptions vopt = c.copt;
  vopt.seed = o.seed + 1;
  const int64_t n = nc * o.valid_per_class;
  // this rank's block of batches: clips, labels (multi-hot) and scores, then every rank's
  const dist::Slice mine = held_out_block(n, o.batch);
  std::vector<std::vector<float>> mfeat(static_cast<size_t>(n));
  std::vector<float> hot(static_cast<size_t>(mine.count() * nc), 0.0f), mine_scores(static_cast<size_t>(mine.count() * nc));
#pragma omp parallel for schedule(dynamic) num_threads(num_threads())
  for (int64_t i = mine.begin; i < mine.end; ++i) {
    MixedClip m = corpus_mixture(1000000 + i, vopt);
    mfeat[static_cast<size_t>(i)] = c.features(m.samples);
    audio::normalise(mfeat[static_cast<size_t>(i)], norm);
    for (int l : m.labels) hot[static_cast<size_t>((i - mine.begin) * nc + l)] = 1.0f;
  }
  for (int64_t k0 = mine.begin; k0 < mine.end; k0 += o.batch) {
    const int64_t b = std::min<int64_t>(o.batch, mine.end - k0);
    Tensor x = empty(Shape{b, 298, 128});
    for (int64_t i = 0; i < b; ++i)
      std::copy(mfeat[static_cast<size_t>(k0 + i)].begin(), mfeat[static_cast<size_t>(k0 + i)].end(), x.data() + i * kWin);
    Tensor logits = model.forward(x, nn::AstTokens::Summary).logits;
    std::copy(logits.data(), logits.data() + b * nc, mine_scores.begin() + (k0 - mine.begin) * nc);
  }
  const std::vector<float> scores = dist::allgatherv(mine_scores), all_hot = dist::allgatherv(hot);
  std::vector<std::vector<int>> mlabels(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i)
    for (int64_t k = 0; k < nc; ++k)
      if (all_hot[static_cast<size_t>(i * nc + k)] > 0) mlabels[static_cast<size_t>(i)].push_back(static_cast<int>(k));
  double ap_sum = 0;
  int64_t classes_with_positives = 0;
  for (int64_t k = 0; k < nc; ++k) {
    std::vector<float> sc;
    std::vector<bool> pos;
    for (int64_t i = 0; i < n; ++i) {
      const auto& l = mlabels[static_cast<size_t>(i)];
      sc.push_back(scores[static_cast<size_t>(i * nc + k)]);
      pos.push_back(std::find(l.begin(), l.end(), static_cast<int>(k)) != l.end());
    }
    const double ap = average_precision(sc, pos);
    if (ap >= 0) {
      ap_sum += ap;
      ++classes_with_positives;
    }
  }
  rep.mixture_map = classes_with_positives > 0 ? ap_sum / static_cast<double>(classes_with_positives) : 0;
  rep.mixture_clips = n;
}

}  // namespace

PretrainReport pretrain_ast(const PretrainOptions& o) {
  if (o.out.empty()) throw Error("pretrain-ast: --out is required");
  const ThreadCountScope thread_scope(o.threads);
  PretrainReport rep;
  rep.preset = o.preset;
  const auto t0 = std::chrono::steady_clock::now();
  auto seconds = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  if (!o.import_hf.empty()) {
    rep = import_hf_checkpoint(o, rep);
    rep.seconds = seconds();
    if (dist::is_root()) write_text_atomic(default_report(o.out, o.report), rep.json());
    return rep;
  }
  check_training_options(o);
  TrainingCorpus corpus;
  open_corpus(o, corpus, rep);
  std::vector<std::vector<float>> vfeat;
  std::vector<int64_t> vlab;
  held_out_windows(corpus, o, vfeat, vlab);
  const audio::NormStats norm = training_norm(corpus);

  nn::AstConfig cfg = nn::ast_preset(o.preset, 298, 128, corpus.classes);
  if (o.fstride > 0) cfg.fstride = o.fstride;
  if (o.tstride > 0) cfg.tstride = o.tstride;
  cfg.validate();
  Generator init_gen = Generator::derive(o.seed, 7);
  nn::AST model(cfg, init_gen);
  train_encoder(model, corpus, o, norm, rep);
  model.eval();
  held_out_accuracy(model, vfeat, vlab, corpus.classes, o.batch, norm, rep);
  if (corpus.mixtures) held_out_mixture_map(model, corpus, o, norm, rep);
  rep.seconds = seconds();
  if (!dist::is_root()) return rep;  // rank 0 alone writes
  save_ast_checkpoint(o.out, model, norm, "generic", rep.classes, o.steps,
                      {{"pretrain.source", rep.source}, {"pretrain.preset", o.preset},
                       {"pretrain.spec_augment", std::to_string(corpus.freq_mask) + "," + std::to_string(corpus.time_mask)},
                       {"pretrain.mix_probability", corpus.mixtures ? std::to_string(o.mix_probability) : "0"}});
  write_text_atomic(default_report(o.out, o.report), rep.json());
  if (!o.quiet)
    std::fprintf(stdout, "pretrain-ast: %s, %lld steps, held-out accuracy %.3f over %zu clips (%lld classes)%s\n",
                 o.preset.c_str(), static_cast<long long>(o.steps), rep.accuracy, vfeat.size(),
                 static_cast<long long>(corpus.classes),
                 corpus.mixtures ? (", mixture mAP " + std::to_string(rep.mixture_map).substr(0, 5)).c_str() : "");
  return rep;
}

}  // namespace ipress::ast
