// data/dataset.h: episode round trip, file-level attributes and masks, the reader's ordering and lazy
// frame reads, the train/valid split, and the schema validator's error messages on broken files.
#include "ipress/data/dataset.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/data/summary.h"
#include "support/error_of.h"
#include "support/temp_dir.h"
#include "unit/data_test_episode.h"

namespace fs = std::filesystem;
using namespace ipress;
using ipress::testing::error_of;
using namespace ipress::data;

namespace {

using ipress::testing::TempDir;

// A valid file with n synthetic demos; returns its path.
std::string make_file(const TempDir& dir, const std::string& name, int n, EpisodeKind kind = EpisodeKind::Demos) {
  const std::string path = dir.file(name);
  h5::File f = h5::File::create(path);
  h5::Group data = f.create_group("data");
  std::vector<std::string> names;
  for (int i = 0; i < n; ++i) {
    names.push_back(episode_name(kind, i));
    write_episode(data, names.back(), testing_support::synthetic_episode(100 + i, i));
  }
  std::vector<std::string> train, valid;
  split_train_valid(names, 0.25, 7, train, valid);
  DatasetInfo info;
  info.kind = kind;
  info.env_json = R"({"button_type": "tactile_12mm"})";
  finish_dataset(f, info, train, valid);
  return path;
}

}  // namespace

TEST(DataDataset, EpisodeRoundTrip) {
  TempDir dir;
  const data::EpisodeRecord rec = testing_support::synthetic_episode(42, 3);
  {
    h5::File f = h5::File::create(dir.file("e.h5"));
    write_episode(f, "demo_0", rec);
  }
  h5::File f = h5::File::open(dir.file("e.h5"));
  const data::EpisodeRecord back = read_episode(f, "demo_0");
  EXPECT_TRUE(testing_support::same_episode(rec, back));
  // rewards/dones for robomimic
  const auto dones = f.open_dataset("demo_0/dones").read<uint8_t>();
  EXPECT_EQ(dones.back(), 1);
  EXPECT_EQ(std::count(dones.begin(), dones.end(), 1), 1);
  EXPECT_EQ(f.open_dataset("demo_0/rewards").read<float>().back(), rec.success ? 1.0f : 0.0f);
}

TEST(DataDataset, PolicyInputRoundTripAndChecks) {
  TempDir dir;
  data::EpisodeRecord rec = testing_support::synthetic_episode(42, 1);
  const int64_t T = static_cast<int64_t>(rec.actions.size());
  rec.policy_input_dim = 2;
  rec.policy_input_kind = "logits";
  for (int64_t i = 0; i < 2 * T; ++i) rec.policy_input.push_back(0.25f * static_cast<float>(i) - 1.0f);
  {
    h5::File f = h5::File::create(dir.file("e.h5"));
    write_episode(f, "rollout_0", rec);
    // a record without one writes no dataset, and reads back without one
    write_episode(f, "rollout_1", testing_support::synthetic_episode(43, 2));
  }
  h5::File f = h5::File::open(dir.file("e.h5"));
  EXPECT_TRUE(testing_support::same_episode(rec, read_episode(f, "rollout_0")));
  EXPECT_EQ(f.open_dataset("rollout_0/obs/policy_input").shape(), (std::vector<uint64_t>{uint64_t(T), 2}));
  EXPECT_FALSE(f.open_group("rollout_1").is_dataset("obs/policy_input"));
  EXPECT_TRUE(read_episode(f, "rollout_1").policy_input.empty());

  h5::File g = h5::File::create(dir.file("bad.h5"));
  data::EpisodeRecord short_input = rec;
  short_input.policy_input.pop_back();
  EXPECT_NE(error_of([&] { write_episode(g, "rollout_0", short_input); }).find("inconsistent policy input"),
            std::string::npos);
  data::EpisodeRecord unnamed = rec;
  unnamed.policy_input_kind.clear();
  EXPECT_NE(error_of([&] { write_episode(g, "rollout_1", unnamed); }).find("inconsistent policy input"),
            std::string::npos);
}

// inspect's click-detector line: rollouts with the soft-sensor's predicted state, against press_step.
TEST(DataDataset, SummaryScoresTheDetectorsPredictedState) {
  TempDir dir;
  const std::string path = dir.file("eval.h5");
  struct Case {
    int press;  // -1: never pressed
    std::vector<int> positive;
  };
  // early + latency 1; latency 0; never pressed but positive (early); pressed, never detected;
  // latency 3
  const std::vector<Case> cases = {{3, {1, 4, 5}}, {2, {2, 3}}, {-1, {0}}, {3, {}}, {1, {4}}};
  {
    h5::File f = h5::File::create(path);
    h5::Group data = f.create_group("data");
    std::vector<std::string> names;
    for (size_t i = 0; i < cases.size(); ++i) {
      data::EpisodeRecord r = testing_support::synthetic_episode(200 + i, 2);  // T = 7
      const int T = static_cast<int>(r.actions.size());
      r.press_step = cases[i].press;
      r.pressed = r.press_step >= 0;
      r.success = r.retracted = r.pressed;
      for (int t = 0; t < T; ++t) r.button_state[static_cast<size_t>(t)] = r.pressed && t >= r.press_step ? 1 : 0;
      r.policy_input.assign(static_cast<size_t>(T), 0.0f);
      for (int t : cases[i].positive) r.policy_input[static_cast<size_t>(t)] = 1.0f;
      r.policy_input_dim = 1;
      r.policy_input_kind = "predicted_state";
      names.push_back(episode_name(EpisodeKind::Rollouts, static_cast<int64_t>(i)));
      write_episode(data, names.back(), r);
    }
    DatasetInfo info;
    info.kind = EpisodeKind::Rollouts;
    info.env_json = R"({"button_type": "tactile_12mm"})";
    finish_dataset(f, info, names, {});
  }
  const DatasetSummary s = summarize_dataset(path);
  EXPECT_EQ(s.policy_input.kind, "predicted_state");
  EXPECT_EQ(s.policy_input.dim, 1);
  EXPECT_EQ(s.policy_input.early_positive, 2);
  EXPECT_EQ(s.policy_input.detected, 3);
  EXPECT_EQ(s.policy_input.missed, 1);
  EXPECT_DOUBLE_EQ(s.policy_input.latency_median_steps, 1.0);  // latencies 1, 0, 3
  const std::string text = format_summary(s);
  EXPECT_NE(text.find("positive before the press in 2 of 5 rollouts; 3 of 4 presses detected, median latency 1 steps"),
            std::string::npos)
      << text;
}

TEST(DataDataset, InconsistentRecordIsRejected) {
  TempDir dir;
  h5::File f = h5::File::create(dir.file("e.h5"));
  data::EpisodeRecord rec = testing_support::synthetic_episode(1, 0);
  rec.eef_pos.pop_back();
  EXPECT_NE(error_of([&] { write_episode(f, "demo_0", rec); }).find("inconsistent episode record"), std::string::npos);
  rec = testing_support::synthetic_episode(1, 0);
  rec.mic_preroll_samples = static_cast<int64_t>(rec.mic.size()) + 1;
  EXPECT_NE(error_of([&] { write_episode(f, "demo_1", rec); }).find("pre-roll"), std::string::npos);
}

TEST(DataDataset, ReaderListsEpisodesInIndexOrderAndLoadsLazily) {
  TempDir dir;
  const std::string path = make_file(dir, "d.h5", 12);
  validate_dataset(path);
  DatasetReader r(path);
  ASSERT_EQ(r.episodes().size(), 12u);
  EXPECT_EQ(r.episodes()[2], "demo_2");
  EXPECT_EQ(r.episodes()[10], "demo_10");  // numeric, not lexicographic
  EXPECT_EQ(r.info().kind, EpisodeKind::Demos);
  EXPECT_EQ(r.info().schema_version, kSchemaVersion);
  EXPECT_EQ(r.info().num_episodes, 12);
  int64_t total = 0;
  for (int i = 0; i < 12; ++i) total += static_cast<int64_t>(testing_support::synthetic_episode(100 + i, i).actions.size());
  EXPECT_EQ(r.info().total, total);
  const data::EpisodeRecord rec = testing_support::synthetic_episode(105, 5);
  const EpisodeMeta m = r.meta("demo_5");
  EXPECT_EQ(m.num_samples, static_cast<int64_t>(rec.actions.size()));
  EXPECT_EQ(m.seed, rec.seed);
  EXPECT_EQ(m.success, rec.success);
  EXPECT_EQ(m.peak_fz_n, rec.peak_fz_n);
  EXPECT_EQ(m.button_type, rec.button_type);
  EXPECT_EQ(m.image_height, rec.image_height);
  EXPECT_EQ(m.mic_preroll_samples, rec.mic_preroll_samples);
  EXPECT_TRUE(testing_support::same_episode(r.load("demo_5"), rec));
  const size_t frame = static_cast<size_t>(rec.image_height * rec.image_width * 3);
  const auto two = r.frames("demo_5", 1, 2);
  ASSERT_EQ(two.size(), 2 * frame);
  EXPECT_TRUE(std::equal(two.begin(), two.end(), rec.wrist_rgb.begin() + frame));
  // masks: a per-episode split, disjoint, covering everything
  const auto train = r.mask("train"), valid = r.mask("valid");
  EXPECT_EQ(valid.size(), 3u);
  std::set<std::string> all(train.begin(), train.end());
  all.insert(valid.begin(), valid.end());
  EXPECT_EQ(all.size(), 12u);
  // the env JSON is also available as robomimic's env_args
  EXPECT_NE(r.file().open_group("data").attr_string("env_args").find("\"env_kwargs\""), std::string::npos);
}

TEST(DataDataset, RolloutsUseTheSameLayout) {
  TempDir dir;
  const std::string path = make_file(dir, "eval.h5", 3, EpisodeKind::Rollouts);
  validate_dataset(path);
  DatasetReader r(path);
  EXPECT_EQ(r.info().kind, EpisodeKind::Rollouts);
  EXPECT_EQ(r.episodes(), (std::vector<std::string>{"rollout_0", "rollout_1", "rollout_2"}));
}

TEST(DataDataset, WholeFileWriterIsAtomicAndValid) {
  TempDir dir;
  const std::string path = dir.file("eval.h5");
  std::vector<data::EpisodeRecord> eps;
  for (int i = 0; i < 3; ++i) eps.push_back(testing_support::synthetic_episode(7 + i, i));
  DatasetInfo info;
  info.kind = EpisodeKind::Rollouts;
  write_dataset_file(path, info, eps);
  validate_dataset(path);
  DatasetReader r(path);
  ASSERT_EQ(r.episodes().size(), 3u);
  EXPECT_TRUE(testing_support::same_episode(r.load("rollout_2"), eps[2]));
  EXPECT_EQ(r.mask("valid").size(), 0u);
  EXPECT_EQ(r.mask("train").size(), 3u);
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  EXPECT_NE(error_of([&] { write_dataset_file(path, info, eps); }).find("already exists"), std::string::npos);
  // a bad record fails without leaving a file behind
  eps[1].button_state.clear();
  EXPECT_THROW(write_dataset_file(dir.file("bad.h5"), info, eps), ipress::Error);
  EXPECT_FALSE(fs::exists(dir.file("bad.h5")));
  EXPECT_FALSE(fs::exists(dir.file("bad.h5.tmp")));
}

TEST(DataDataset, SplitIsDeterministicAndPerEpisode) {
  std::vector<std::string> names;
  for (int i = 0; i < 20; ++i) names.push_back("demo_" + std::to_string(i));
  std::vector<std::string> t1, v1, t2, v2, t3, v3;
  split_train_valid(names, 0.1, 5, t1, v1);
  split_train_valid(names, 0.1, 5, t2, v2);
  split_train_valid(names, 0.1, 6, t3, v3);
  EXPECT_EQ(v1, v2);
  EXPECT_EQ(t1, t2);
  EXPECT_EQ(v1.size(), 2u);
  EXPECT_EQ(t1.size(), 18u);
  EXPECT_NE(v1, v3);  // another seed picks other episodes (a fixed, checked pair of seeds)
  split_train_valid(names, 0.0, 5, t1, v1);
  EXPECT_TRUE(v1.empty());
  split_train_valid({"demo_0", "demo_1"}, 0.01, 5, t1, v1);  // > 0 -> at least one when n >= 2
  EXPECT_EQ(v1.size(), 1u);
  EXPECT_THROW(split_train_valid(names, 1.0, 5, t1, v1), ipress::Error);
}

TEST(DataDataset, ValidatorNamesTheProblem) {
  TempDir dir;
  // not HDF5
  const std::string text = dir.file("text.h5");
  std::ofstream(text) << "not hdf5";
  EXPECT_NE(error_of([&] { validate_dataset(text); }).find("not an HDF5 file"), std::string::npos);
  // HDF5 but not ipress
  {
    h5::File f = h5::File::create(dir.file("other.h5"));
    f.write_dataset("x", std::vector<float>{1, 2}, {2});
  }
  EXPECT_NE(error_of([&] { validate_dataset(dir.file("other.h5")); }).find("not an ipress dataset"), std::string::npos);

  auto broken = [&](const std::string& name, const std::function<void(h5::File&)>& damage) {
    const std::string path = make_file(dir, name, 2);
    {
      h5::File f = h5::File::open(path, h5::File::Mode::ReadWrite);
      damage(f);
    }
    return error_of([&] { validate_dataset(path); });
  };
  std::string e = broken("version.h5", [](h5::File& f) { f.open_group("data").set_attr("schema_version", int64_t{99}); });
  EXPECT_NE(e.find("schema version 99"), std::string::npos) << e;
  e = broken("kindless.h5", [](h5::File& f) {
    h5::Group g = f.open_group("data/demo_1");
    const uint64_t T = static_cast<uint64_t>(g.attr_int("num_samples"));
    g.write_dataset("obs/policy_input", std::vector<float>(T, 0.0f), {T, 1});
  });
  EXPECT_NE(e.find("/data/demo_1/obs/policy_input: attribute 'kind' missing"), std::string::npos) << e;
  auto with_input = [&](const std::string& name, const std::string& kind, uint64_t dim) {
    return broken(name, [&](h5::File& f) {
      h5::Group g = f.open_group("data/demo_1");
      const uint64_t T = static_cast<uint64_t>(g.attr_int("num_samples"));
      g.write_dataset("obs/policy_input", std::vector<float>(T * dim, 0.0f), {T, dim}).set_attr("kind", kind);
    });
  };
  e = with_input("unknown_kind.h5", "pressure", 1);
  EXPECT_NE(e.find("obs/policy_input: unknown kind 'pressure'"), std::string::npos) << e;
  e = with_input("wide_state.h5", "predicted_state", 2);
  EXPECT_NE(e.find("kind 'predicted_state' has one value per step, not 2"), std::string::npos) << e;
  EXPECT_EQ(with_input("logits.h5", "logits", 2), "");  // a valid one
  e = broken("missing.h5", [](h5::File& f) { f.open_group("data/demo_1/obs").remove("eef_pos"); });
  EXPECT_NE(e.find("/data/demo_1/obs/eef_pos: dataset missing"), std::string::npos) << e;
  e = broken("shape.h5", [](h5::File& f) {
    h5::Group g = f.open_group("data/demo_0");
    const int64_t T = g.attr_int("num_samples");
    g.remove("actions");
    g.write_dataset("actions", std::vector<float>(static_cast<size_t>(T) * 2, 0.0f), {static_cast<uint64_t>(T), 2});
  });
  EXPECT_NE(e.find("/data/demo_0/actions: shape ("), std::string::npos) << e;
  EXPECT_NE(e.find(",2), expected ("), std::string::npos) << e;
  e = broken("dtype.h5", [](h5::File& f) {
    h5::Group g = f.open_group("data/demo_0/obs");
    const auto v = g.open_dataset("button_state").read<float>();
    g.remove("button_state");
    g.write_dataset("button_state", v, {v.size()});
  });
  EXPECT_NE(e.find("button_state: dtype float32, expected uint8"), std::string::npos) << e;
  e = broken("nan.h5", [](h5::File& f) {
    h5::Group g = f.open_group("data/demo_1/audio");
    h5::Dataset old = g.open_dataset("mic");
    auto v = old.read<float>();
    const double rate = old.attr_double("rate_hz");
    const int64_t pre = old.attr_int("preroll_samples");
    v[123] = std::nanf("");
    g.remove("mic");
    h5::Dataset d = g.write_dataset("mic", v, {v.size()});
    d.set_attr("rate_hz", rate);
    d.set_attr("preroll_samples", pre);
  });
  EXPECT_NE(e.find("/data/demo_1/audio/mic: NaN at element 123"), std::string::npos) << e;
  e = broken("mask.h5", [](h5::File& f) {
    f.open_group("mask").remove("valid");
    f.write_strings("mask/valid", {"demo_7"});
  });
  EXPECT_NE(e.find("/mask/valid: names 'demo_7'"), std::string::npos) << e;
  e = broken("total.h5", [](h5::File& f) { f.open_group("data").set_attr("total", int64_t{1}); });
  EXPECT_NE(e.find("total = 1"), std::string::npos) << e;
}
