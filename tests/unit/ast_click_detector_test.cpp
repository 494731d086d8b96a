// ast/click_detector.h: metrics against closed-form counts and a brute-force ROC-AUC, the
// logistic probe on separable data, AST checkpoint checks (another model, wrong input size), and
// fine-tuning: report consistency and --resume giving the same weights as an uninterrupted run.
#include "ipress/ast/click_detector.h"
#include "ipress/ast/features.h"
#include "ipress/ast/mixing.h"
#include "ipress/ast/probe.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/data/audio_windows.h"
#include "ipress/data/feature_cache.h"
#include "ipress/io/safetensors.h"
#include "ipress/nn/linear.h"
#include "unit/click_test_data.h"

using namespace ipress;
using namespace ipress::audio;
using namespace ipress::ast;
using testing_support::ClickTempDir;

TEST(ClickMetrics, ConfusionAndRatesMatchHandCounts) {
  const std::vector<float> p = {0.9f, 0.8f, 0.2f, 0.6f, 0.1f, 0.4f, 0.7f, 0.3f};
  const std::vector<uint8_t> y = {1, 1, 1, 0, 0, 0, 1, 0};
  const BinaryMetrics m = binary_metrics(p, y, 0.5);
  EXPECT_EQ(m.tp, 3); EXPECT_EQ(m.fn, 1); EXPECT_EQ(m.fp, 1); EXPECT_EQ(m.tn, 3);
  EXPECT_DOUBLE_EQ(m.precision, 0.75);
  EXPECT_DOUBLE_EQ(m.recall, 0.75);
  EXPECT_DOUBLE_EQ(m.f1, 0.75);
  EXPECT_DOUBLE_EQ(m.fn_rate, 0.25);
  EXPECT_DOUBLE_EQ(m.fp_rate, 0.25);
  // AUC by brute force over (pos, neg) pairs, ties 1/2.
  double wins = 0;
  int pairs = 0;
  for (size_t i = 0; i < p.size(); ++i)
    for (size_t j = 0; j < p.size(); ++j)
      if (y[i] && !y[j]) { wins += p[i] > p[j] ? 1 : p[i] == p[j] ? 0.5 : 0; ++pairs; }
  EXPECT_DOUBLE_EQ(m.roc_auc, wins / pairs);
  EXPECT_DOUBLE_EQ(roc_auc({0.5f, 0.5f, 0.5f}, {1, 0, 1}), 0.5);
  EXPECT_DOUBLE_EQ(roc_auc({0.1f, 0.2f}, {1, 1}), 0.5);  // one class absent
  EXPECT_THROW(binary_metrics({0.1f}, {1, 0}), Error);
}

// error_profile against hand-placed errors: two 8-step episodes pressed at steps 3-4 and released
// (labels 0 again from step 5), predictions equal to the labels except where flipped below.
TEST(ClickMetrics, ErrorProfileLocatesErrorsAroundThePress) {
  ClickTempDir dir("errors");
  const std::string data = dir.file("d.h5");
  runs::CollectOptions c;
  c.episodes = 2;
  c.out = data;
  c.seed = 3;
  c.threads = 1;
  c.progress = false;
  c.overwrite = true;
  runs::collect_episodes(
      c,
      [](uint64_t seed, int64_t, int) {
        data::EpisodeRecord r = testing_support::click_episode(seed, 3);  // index 3: 8 steps
        r.button_state = {0, 0, 0, 1, 1, 0, 0, 0};
        r.press_step = 3;
        return r;
      },
      R"({"source": "click_test"})");
  data::DatasetReader reader(data);
  const data::AudioWindows w(reader, {});
  ASSERT_EQ(w.num_episodes(), 2);
  ASSERT_EQ(w.size(), 16);
  std::vector<float> prob;
  for (int64_t e = 0; e < 2; ++e)
    for (uint8_t y : w.episode(e).labels) prob.push_back(y ? 0.9f : 0.1f);
  auto flip = [&](int64_t e, int64_t t) { float& p = prob[static_cast<size_t>(e * 8 + t)]; p = 1.0f - p; };
  flip(1, 0);  // early FP: the onset (3) is more than contact_steps = 2 ahead
  flip(1, 1);  // contact FP: 2 steps before the onset
  flip(1, 6);  // FP after the press (released at 5)
  flip(1, 3);  // FN at the onset (onset_steps = 1)
  flip(1, 4);  // FN one step into the press: not an onset error
  flip(0, 7);  // one FP after the press in the other episode
  const ErrorProfile r = error_profile(w, prob, 0.5, /*onset_steps=*/1, /*contact_steps=*/2);
  EXPECT_EQ(r.fn, 2);
  EXPECT_EQ(r.fn_onset, 1);
  EXPECT_EQ(r.fp, 4);
  EXPECT_EQ(r.fp_contact, 1);
  EXPECT_EQ(r.fp_after, 2);
  ASSERT_EQ(r.fp_episodes.size(), 2u);
  EXPECT_EQ(r.fp_episodes[0].first, w.episode(1).name);
  EXPECT_EQ(r.fp_episodes[0].second, 3);
  EXPECT_EQ(r.fp_episodes[1].second, 1);
  // a wider contact window takes the early one too; at most one episode listed when asked
  const ErrorProfile wide = error_profile(w, prob, 0.5, 1, 3, 1);
  EXPECT_EQ(wide.fp_contact, 2);
  EXPECT_EQ(wide.fp_episodes.size(), 1u);
  EXPECT_THROW(error_profile(w, std::vector<float>(15, 0.f), 0.5, 1, 2), Error);
  EXPECT_THROW(error_profile(w, prob, 0.5, -1, 2), Error);
  EXPECT_EQ(data::press_onsets(w.episode(0)), (std::vector<int64_t>{3}));
}

TEST(ClickMetrics, LogisticProbeSeparatesLinearlySeparableData) {
  Generator g(5);
  const int64_t n = 400, d = 6;
  std::vector<float> x(n * d);
  std::vector<uint8_t> y(n);
  for (int64_t i = 0; i < n; ++i) {
    double s = 0;
    for (int64_t j = 0; j < d; ++j) { x[i * d + j] = float(g.normal()); s += (j == 0 ? 2.0 : j == 1 ? -1.0 : 0.0) * x[i * d + j]; }
    y[i] = (s > 1.0) ? 1 : 0;  // imbalanced (~20 % positive)
  }
  const std::vector<float> p = logistic_probe(x, y, x, d, 1e-4);
  const BinaryMetrics m = binary_metrics(p, y);
  EXPECT_GT(m.f1, 0.95);
  EXPECT_GT(m.roc_auc, 0.995);
  // Features without information: the probe cannot do better than chance on fresh data.
  std::vector<float> noise(n * d), fresh(n * d);
  for (float& v : noise) v = float(g.normal());
  for (float& v : fresh) v = float(g.normal());
  const BinaryMetrics m2 = binary_metrics(logistic_probe(noise, y, fresh, d), y);
  EXPECT_LT(m2.roc_auc, 0.7);

  // The raw affine form (what the LP-FT head is initialised with) gives the same probabilities:
  // sigmoid(raw_bias + raw_weight . x) == predict(x).
  const LogisticProbe probe = fit_logistic_probe(x, y, d, 1e-4);
  const std::vector<float> w = probe.raw_weight(), pp = probe.predict(x);
  for (int64_t i = 0; i < n; i += 37) {
    double z = probe.raw_bias();
    for (int64_t j = 0; j < d; ++j) z += double(w[size_t(j)]) * x[size_t(i * d + j)];
    EXPECT_NEAR(1.0 / (1.0 + std::exp(-z)), pp[size_t(i)], 1e-5) << "row " << i;
  }
}

TEST(ClickCheckpoint, RejectsOtherModelsAndWrongInputSizes) {
  ClickTempDir dir("ckpt");
  Generator g(1);
  nn::Linear lin(3, 2, g);
  io::CheckpointMeta meta;
  meta.model_type = "linear";
  io::save_checkpoint(dir.file("lin.safetensors"), lin, meta);
  try {
    load_ast_checkpoint(dir.file("lin.safetensors"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("expected an AST"), std::string::npos) << e.what();
  }
  nn::AstConfig cfg = nn::ast_preset("ast-tiny", 200, 128, 3);
  nn::AST small(cfg, g);
  save_ast_checkpoint(dir.file("t200.safetensors"), small, NormStats{}, "generic", {"a", "b", "c"}, 0);
  try {
    load_ast_checkpoint(dir.file("t200.safetensors"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("does not match the audio frontend"), std::string::npos) << e.what();
  }
  nn::AST ok(nn::ast_preset("ast-tiny", 298, 128, 3), g);
  NormStats s;
  s.mean = -3.5f;
  s.std = 2.25f;
  save_ast_checkpoint(dir.file("ok.safetensors"), ok, s, "generic", {"a", "b", "c"}, 5);
  AstCheckpoint ck = load_ast_checkpoint(dir.file("ok.safetensors"));
  EXPECT_EQ(ck.task, "generic");
  EXPECT_EQ(ck.classes, (std::vector<std::string>{"a", "b", "c"}));
  EXPECT_FLOAT_EQ(ck.norm.mean, -3.5f);
  EXPECT_FLOAT_EQ(ck.norm.std, 2.25f);
  EXPECT_EQ(ck.meta.step, 5);
  EXPECT_EQ(ck.model->state_dict()[3].second.to_vector(), ok.state_dict()[3].second.to_vector());
}

namespace {
void write_generic(const std::string& path, uint64_t seed) {
  Generator g(seed);
  nn::AST m(nn::ast_preset("ast-tiny", 298, 128, 4), g);
  save_ast_checkpoint(path, m, NormStats{}, "generic", {"a", "b", "c", "d"}, 0);
}
}  // namespace

TEST(ClickFinetune, ReportCountsAndResumeEqualsUninterrupted) {
  ClickTempDir dir("finetune");
  const std::string data = dir.file("d.h5"), init = dir.file("g.safetensors");
  testing_support::write_click_dataset(data, 3);
  write_generic(init, 2);
  FinetuneOptions o;
  o.data = data;
  o.init = init;
  o.out = dir.file("a.safetensors");
  o.epochs = 2;
  o.lr = 1e-4;
  o.batch = 2;
  o.threads = 1;
  o.max_steps_per_epoch = 2;
  o.quiet = true;
  o.probe = true;
  o.head_from_probe = false;  // the resumed run below skips the probe, so both start from a random head
  o.features_out = dir.file("a_feats.h5");
  const FinetuneReport a = finetune_ast(o);
  EXPECT_EQ(a.epoch_loss.size(), 2u);
  EXPECT_EQ(a.train.n, a.train_windows);
  EXPECT_EQ(a.valid.n, a.valid_windows);
  EXPECT_EQ(a.train.tp + a.train.fn, a.train_positive);
  EXPECT_EQ(a.valid.tp + a.valid.fn, a.valid_positive);
  EXPECT_DOUBLE_EQ(a.pos_weight, double(a.train_windows - a.train_positive) / a.train_positive);
  EXPECT_TRUE(a.probed);
  EXPECT_EQ(a.probe_valid.n, a.valid_windows);
  EXPECT_EQ(a.valid_latency.presses, 1);  // one valid episode, pressed
  // The report file parses and names the imbalance handling.
  std::ifstream rf(dir.file("a.json"));
  const nlohmann::json j = nlohmann::json::parse(rf);
  EXPECT_EQ(j["valid"]["confusion"]["tp"].get<int64_t>(), a.valid.tp);
  EXPECT_EQ(a.valid_errors.fn, a.valid.fn);
  EXPECT_EQ(a.valid_errors.fp, a.valid.fp);
  EXPECT_EQ(a.train_errors.fp, a.train.fp);
  EXPECT_EQ(j["errors"]["valid"]["fp"].get<int64_t>(), a.valid.fp);
  EXPECT_EQ(j["errors"]["train"]["fn"].get<int64_t>(), a.train.fn);
  EXPECT_NE(j["imbalance"].get<std::string>().find("pos_weight"), std::string::npos);
  AstCheckpoint click = load_ast_checkpoint(o.out);
  EXPECT_EQ(click.task, "click");
  EXPECT_EQ(click.model->config().num_classes, 1);
  EXPECT_EQ(j["head_init"].get<std::string>(), "random");
  EXPECT_DOUBLE_EQ(a.distractor_mix, 0.3);  // the quick preset's foreign-sound mixing (unset in o)

  // The feature cache written from the final evaluation is the one `ipress features` makes from the
  // checkpoint (other batch size: 16 instead of 2), and is valid for it.
  {
    ast::FeatureCacheOptions f;
    f.data = data;
    f.ast = o.out;
    f.out = dir.file("a_feats.h5");
    f.threads = 1;
    f.quiet = true;
    EXPECT_EQ(ast::ensure_feature_cache(f), ast::CacheStatus::Reused);
    f.out = dir.file("b_feats.h5");
    EXPECT_EQ(ast::ensure_feature_cache(f), ast::CacheStatus::Built);
    const data::FeatureCache fa(dir.file("a_feats.h5")), fb(f.out);
    EXPECT_TRUE(fa.matches(o.out));
    EXPECT_EQ(fa.ast_task(), "click");
    ASSERT_EQ(fa.episodes(), fb.episodes());
    ASSERT_EQ(fa.episodes().size(), 3u);
    for (const std::string& ep : fa.episodes()) {
      const std::vector<float> ea = fa.embedding(ep), eb = fb.embedding(ep), la = fa.logits(ep), lb = fb.logits(ep);
      ASSERT_EQ(ea.size(), eb.size()) << ep;
      ASSERT_EQ(la.size(), lb.size()) << ep;
      for (size_t i = 0; i < ea.size(); ++i) ASSERT_NEAR(ea[i], eb[i], 1e-5f) << ep << " " << i;
      for (size_t i = 0; i < la.size(); ++i) ASSERT_NEAR(la[i], lb[i], 1e-5f) << ep << " " << i;
      EXPECT_EQ(fa.predicted_state(ep), fb.predicted_state(ep)) << ep;
    }
  }
  o.features_out.clear();

  // LP-FT: with the head from the probe and no training step (lr ~ 0), the model is the probe:
  // its valid metrics equal the probe's.
  FinetuneOptions l = o;
  l.out = dir.file("l.safetensors");
  l.head_from_probe = true;
  l.epochs = 1;
  l.lr = 1e-30;
  const FinetuneReport lr0 = finetune_ast(l);
  EXPECT_TRUE(lr0.head_from_probe);
  EXPECT_EQ(lr0.valid.tp, lr0.probe_valid.tp);
  EXPECT_EQ(lr0.valid.fp, lr0.probe_valid.fp);
  EXPECT_NEAR(lr0.valid.roc_auc, lr0.probe_valid.roc_auc, 1e-9);

  // Interrupted after epoch 1 (stop_after_epochs), then resumed: the same weights as a.
  FinetuneOptions c = o;
  c.out = dir.file("c.safetensors");
  c.probe = false;
  c.stop_after_epochs = 1;
  const FinetuneReport c1 = finetune_ast(c);
  EXPECT_EQ(c1.epoch_loss.size(), 1u);
  c.stop_after_epochs = 0;
  c.resume = true;
  const FinetuneReport c2 = finetune_ast(c);
  EXPECT_EQ(c2.epoch_loss, a.epoch_loss);
  io::SafetensorsFile fa = io::read_safetensors(o.out), fc = io::read_safetensors(c.out);
  ASSERT_EQ(fa.names(), fc.names());
  for (const std::string& name : fa.names())
    if (name.rfind("optimizer.step", 0) != 0) {
      ASSERT_EQ(fa.get_f32(name).values, fc.get_f32(name).values) << name;
    }
  // The final valid evaluation is the last epoch's validation pass (reused, not recomputed); a
  // resumed run with every epoch done trains nothing and evaluates the checkpoint afresh: the same.
  EXPECT_EQ(a.valid.tp, a.epoch_valid.back().tp);
  EXPECT_EQ(a.valid.fp, a.epoch_valid.back().fp);
  EXPECT_DOUBLE_EQ(a.valid.roc_auc, a.epoch_valid.back().roc_auc);
  const FinetuneReport c3 = finetune_ast(c);
  EXPECT_TRUE(c3.epoch_valid.empty());
  EXPECT_EQ(c3.valid.tp, a.valid.tp);
  EXPECT_EQ(c3.valid.fp, a.valid.fp);
  EXPECT_DOUBLE_EQ(c3.valid.roc_auc, a.valid.roc_auc);
  EXPECT_EQ(a.epoch_valid_epochs, (std::vector<int>{1, 2}));

  // Validation every 2nd epoch: only epoch 2 (the last) is validated; the model, its losses and its
  // final metrics are a's. A call stopped after epoch 1 validates its last epoch all the same.
  FinetuneOptions v = o;
  v.out = dir.file("v.safetensors");
  v.valid_every = 2;
  const FinetuneReport va = finetune_ast(v);
  EXPECT_EQ(va.epoch_valid_epochs, (std::vector<int>{2}));
  ASSERT_EQ(va.epoch_valid.size(), 1u);
  EXPECT_EQ(va.epoch_loss, a.epoch_loss);
  EXPECT_EQ(va.valid.tp, a.valid.tp);
  EXPECT_EQ(va.valid.fp, a.valid.fp);
  EXPECT_DOUBLE_EQ(va.valid.roc_auc, a.valid.roc_auc);
  EXPECT_DOUBLE_EQ(va.train.roc_auc, a.train.roc_auc);
  io::SafetensorsFile fv = io::read_safetensors(v.out);
  for (const std::string& name : fa.names())
    if (name.rfind("optimizer.step", 0) != 0) {
      ASSERT_EQ(fa.get_f32(name).values, fv.get_f32(name).values) << name;
    }
  v.out = dir.file("v1.safetensors");
  v.stop_after_epochs = 1;
  EXPECT_EQ(finetune_ast(v).epoch_valid_epochs, (std::vector<int>{1}));
  v.valid_every = 0;
  EXPECT_THROW(finetune_ast(v), Error);
}

TEST(ClickFinetune, BadInputs) {
  ClickTempDir dir("finetune_bad");
  const std::string init = dir.file("g.safetensors");
  write_generic(init, 2);
  FinetuneOptions o;
  o.init = init;
  o.out = dir.file("x.safetensors");
  o.quiet = true;
  o.data = dir.file("nolabels.h5");
  testing_support::write_click_dataset(o.data, 3, 144000, /*labels=*/false);
  try { finetune_ast(o); FAIL(); } catch (const Error& e) { EXPECT_NE(std::string(e.what()).find("button_state"), std::string::npos) << e.what(); }
  o.data = dir.file("nolabels.h5");
  o.distractor_mix = 1.5;
  try { finetune_ast(o); FAIL(); } catch (const Error& e) { EXPECT_NE(std::string(e.what()).find("distractor-mix"), std::string::npos) << e.what(); }
  o.distractor_mix.reset();
  o.max_steps_per_epoch = -1;
  try { finetune_ast(o); FAIL(); } catch (const Error& e) { EXPECT_NE(std::string(e.what()).find("max-steps-per-epoch"), std::string::npos) << e.what(); }
  o.max_steps_per_epoch.reset();
  o.data = dir.file("ok.h5");
  testing_support::write_click_dataset(o.data, 3);
  o.features_out = dir.file("f.h5");
  o.negatives_per_positive = 2;  // the train evaluation is then a sample: no cache of every step
  try { finetune_ast(o); FAIL(); } catch (const Error& e) { EXPECT_NE(std::string(e.what()).find("--features"), std::string::npos) << e.what(); }
  EXPECT_FALSE(std::filesystem::exists(o.features_out));
  o.negatives_per_positive = 0;
  for (const std::string& clash : {o.out, o.data}) {  // the cache would overwrite the checkpoint / its input
    o.features_out = clash;
    try { finetune_ast(o); FAIL() << clash; } catch (const Error& e) { EXPECT_NE(std::string(e.what()).find("its own file"), std::string::npos) << e.what(); }
  }
  EXPECT_FALSE(std::filesystem::exists(o.out));
  o.features_out.clear();
  o.data = dir.file("novalid.h5");
  testing_support::write_click_dataset(o.data, 3, 144000, true, 0.0);
  try { finetune_ast(o); FAIL(); } catch (const Error& e) { EXPECT_NE(std::string(e.what()).find("valid"), std::string::npos) << e.what(); }
  EXPECT_FALSE(std::filesystem::exists(o.out));
}

namespace {
// One epoch of one step of 4 windows, no probe, on 4 click episodes and a fresh generic encoder in dir.
FinetuneOptions one_step_options(const ClickTempDir& dir, const std::string& out) {
  FinetuneOptions o;
  o.data = dir.file("d.h5");
  o.init = dir.file("g.safetensors");
  testing_support::write_click_dataset(o.data, 4);
  write_generic(o.init, 2);
  o.out = dir.file(out);
  o.epochs = 1;
  o.batch = 4;
  o.threads = 1;
  o.max_steps_per_epoch = 1;
  o.quiet = true;
  o.probe = false;
  return o;
}
}  // namespace

TEST(ClickFinetune, BalancedSamplingCountsAndWeight) {
  ClickTempDir dir("finetune_bal");
  FinetuneOptions o = one_step_options(dir, "b.safetensors");
  const std::string data = o.data;
  o.negatives_per_positive = 1;
  o.hard_radius = 1;
  const FinetuneReport r = finetune_ast(o);
  // Expected by hand from the training episodes' labels: positives, negatives within 1 step of a
  // press onset, and min(#other negatives, 1 x #positives).
  data::DatasetReader reader(data);
  int64_t pos = 0, hard = 0, easy = 0;
  for (const std::string& name : reader.mask("train")) {
    const std::vector<uint8_t> y = reader.load(name).button_state;
    for (size_t t = 0; t < y.size(); ++t) {
      if (y[t]) { ++pos; continue; }
      const bool near = (t + 1 < y.size() && y[t + 1] && (t == 0 || !y[t])) || (t >= 1 && y[t - 1] && (t < 2 || !y[t - 2]));
      (near ? hard : easy)++;
    }
  }
  EXPECT_TRUE(r.balanced);
  EXPECT_EQ(r.train_positive, pos);
  EXPECT_EQ(r.epoch_windows, pos + hard + std::min(easy, pos));
  EXPECT_DOUBLE_EQ(r.pos_weight, double(hard + std::min(easy, pos)) / pos);
}

// Press emphasis: the windows from contact_steps before to onset_steps after each press onset of
// the training split are counted by hand and come press_emphasis times into an epoch.
TEST(ClickFinetune, PressEmphasisCountsTheWindowsAroundEachPress) {
  ClickTempDir dir("finetune_emph");
  FinetuneOptions o = one_step_options(dir, "e.safetensors");
  const std::string data = o.data;
  o.onset_steps = 2;
  o.contact_steps = 3;
  data::DatasetReader reader(data);
  int64_t around = 0, windows = 0;
  for (const std::string& name : reader.mask("train")) {
    const std::vector<uint8_t> y = reader.load(name).button_state;
    windows += static_cast<int64_t>(y.size());
    for (size_t p = 0; p < y.size(); ++p)
      if (y[p] && (p == 0 || !y[p - 1]))
        for (int64_t t = int64_t(p) - 3; t < int64_t(p) + 2; ++t) around += t >= 0 && t < int64_t(y.size());
  }
  ASSERT_GT(around, 0);
  const FinetuneReport d = finetune_ast(o);  // unset: off
  EXPECT_EQ(d.press_emphasis, 1);
  EXPECT_EQ(d.emphasised_windows, 0);
  o.press_emphasis = 4;
  const FinetuneReport q = finetune_ast(o);
  EXPECT_EQ(q.press_emphasis, 4);
  EXPECT_EQ(q.emphasised_windows, around);
  EXPECT_EQ(q.epoch_windows, windows + 3 * around);
  std::ifstream rf(dir.file("e.json"));
  EXPECT_EQ(nlohmann::json::parse(rf)["press_emphasis"]["weight"].get<int>(), 4);
  EXPECT_EQ(d.epoch_windows, windows);
  o.press_emphasis = -1;
  try { finetune_ast(o); FAIL(); } catch (const Error& e) { EXPECT_NE(std::string(e.what()).find("press-emphasis"), std::string::npos) << e.what(); }
}

// Foreign-sound mixing: power addition per mel cell, and a distractor track that holds events
// well above its floor, the same for the same seed.
TEST(ClickFinetune, DistractorTrackAndPowerAdditiveMixing) {
  const std::vector<float> track = distractor_track_fbank(20.0, 1.0, 7);
  ASSERT_EQ(track.size() % 128, 0u);
  const int64_t frames = static_cast<int64_t>(track.size()) / 128;
  EXPECT_NEAR(double(frames), 1998.0, 1.0);  // 20 s of 10-ms frames
  // per-frame peak over the bins: the floor (no room sound) and events far above it
  std::vector<float> peak(static_cast<size_t>(frames), -1e30f);
  for (int64_t f = 0; f < frames; ++f)
    for (int64_t b = 0; b < 128; ++b) peak[size_t(f)] = std::max(peak[size_t(f)], track[size_t(f * 128 + b)]);
  std::vector<float> sorted = peak;
  std::sort(sorted.begin(), sorted.end());
  const float floor = sorted[sorted.size() / 2], top = sorted.back();
  EXPECT_GT(top - floor, 10.0f) << "no distractor event in 20 s at 1/s";  // > 10 nepers of energy
  EXPECT_EQ(distractor_track_fbank(20.0, 1.0, 7), track);
  EXPECT_NE(distractor_track_fbank(20.0, 1.0, 8), track);

  // mix_log_mel: log(e^a + e^b) per cell, rows frame0.. of the track
  std::vector<float> w(2 * 128), t(5 * 128);
  for (size_t i = 0; i < w.size(); ++i) w[i] = -3.0f + 0.01f * float(i);
  for (size_t i = 0; i < t.size(); ++i) t[i] = -8.0f + 0.02f * float(i);
  std::vector<float> m = w;
  mix_log_mel(m.data(), 2, t, 3);
  for (size_t i = 0; i < m.size(); i += 17)
    EXPECT_NEAR(m[i], std::log(std::exp(double(w[i])) + std::exp(double(t[3 * 128 + i]))), 1e-5) << i;
  EXPECT_THROW(mix_log_mel(m.data(), 2, t, 4), Error);
}

// The motor track: segments at rest (the floor) and moving, far above it; deterministic per seed.
TEST(ClickFinetune, MotorTrackMovesAndRests) {
  const std::vector<float> track = motor_track_fbank(30.0, 0.075, 5);
  ASSERT_EQ(track.size() % 128, 0u);
  const int64_t frames = static_cast<int64_t>(track.size()) / 128;
  EXPECT_NEAR(double(frames), 2998.0, 1.0);  // 30 s of 10-ms frames (two microphones: 15 s each)
  std::vector<float> energy(static_cast<size_t>(frames), 0.0f);
  for (int64_t f = 0; f < frames; ++f)
    for (int64_t b = 0; b < 128; ++b) energy[size_t(f)] += track[size_t(f * 128 + b)] / 128.0f;
  std::vector<float> sorted = energy;
  std::sort(sorted.begin(), sorted.end());
  const float quiet = sorted[sorted.size() / 20], loud = sorted[sorted.size() * 19 / 20];
  EXPECT_GT(loud - quiet, 3.0f) << "no rest or no motion in 30 s";
  EXPECT_EQ(motor_track_fbank(30.0, 0.075, 5), track);
  EXPECT_NE(motor_track_fbank(30.0, 0.075, 6), track);
  EXPECT_THROW(motor_track_fbank(2.0, 0.075, 5), Error);
  EXPECT_THROW(motor_track_fbank(30.0, 0.0, 5), Error);
}
