// `ipress wasserstein-report` end to end: small synthetic expert/eval files written with the
// library's dataset writer, the command run as a user would, report.json checked against
// statistics computed here independently, the other outputs checked for existence and form, and
// the bad-input cases (other cell configuration, non-ipress file, wrong kind, 0 successes).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "ipress/base/rng.h"
#include "ipress/data/dataset.h"
#include "ipress/data/hdf5.h"
#include "support/run_command.h"

namespace {

namespace fs = std::filesystem;
namespace h5 = ipress::data::h5;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;
using nlohmann::json;

const char* kEnv = R"({"button":{"type":"tactile_12mm","actuation_force_n":3.0},"control_rate_hz":10})";
const char* kOtherEnv = R"({"button":{"type":"tactile_12mm","actuation_force_n":4.5},"control_rate_hz":10})";

struct Episode {
  bool success;
  double peak_fz_n;
};

// A tiny but schema-complete episode (2 steps of 4x4 images, a short mic stream).
ipress::data::EpisodeRecord tiny_record(const Episode& e, uint64_t seed) {
  ipress::data::EpisodeRecord r;
  r.seed = seed;
  r.button_type = "tactile_12mm";
  r.image_height = 4;
  r.image_width = 4;
  const int T = 2;
  r.actions.assign(T, {0.0f, 0.0f, -0.001f});
  r.wrist_rgb.assign(static_cast<size_t>(T) * 4 * 4 * 3, 128);
  r.button_state = {0, static_cast<uint8_t>(e.success ? 1 : 0)};
  r.eef_pos.assign(T, {0.0f, 0.0f, 0.05f});
  r.mic.assign(64, 0.0f);
  r.mic_preroll_samples = 32;
  r.wrench.assign(8, {0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f});
  r.pressed = r.retracted = r.success = e.success;
  r.press_step = e.success ? 1 : -1;
  r.peak_fz_n = e.peak_fz_n;
  return r;
}

void write_file(const fs::path& path, ipress::data::EpisodeKind kind, const std::string& env,
                const std::vector<Episode>& episodes, const std::string& policy = "", const std::string& strategy = "",
                const std::string& training_seed = "", uint64_t eval_seed = 0, const std::string& ast_hash = "") {
  h5::File f = h5::File::create(path.string());
  h5::Group data = f.require_group("data");
  std::vector<std::string> names;
  for (size_t i = 0; i < episodes.size(); ++i) {
    names.push_back(ipress::data::episode_name(kind, static_cast<int64_t>(i)));
    ipress::data::write_episode(data, names.back(), tiny_record(episodes[i], 100 + i));
  }
  ipress::data::DatasetInfo info;
  info.kind = kind;
  info.env_json = env;
  ipress::data::finish_dataset(f, info, names, {});
  if (!policy.empty()) data.set_attr("policy", policy);
  if (!strategy.empty()) data.set_attr("strategy", strategy);
  if (!training_seed.empty()) data.set_attr("training_seed", training_seed);
  if (eval_seed != 0) data.set_attr("seed", eval_seed);
  // what `evaluate` records of the policy and the AST it heard (rollouts.cpp identity_json)
  if (!ast_hash.empty())
    data.set_attr("run_identity", std::string("{\"policy\": \"fnv1a64:00000000000000aa ast ") + ast_hash + "\", \"seed\": 1}");
  f.close();
}

// Peak forces around `centre` N; `successes` of `n` episodes succeed (spread over the file).
std::vector<Episode> episodes(int n, int successes, double centre, double spread, uint64_t seed) {
  ipress::Generator g(seed);
  std::vector<Episode> out;
  for (int i = 0; i < n; ++i) {
    const bool ok = (i * successes) / n != ((i + 1) * successes) / n;
    out.push_back({ok, std::max(0.2, centre + spread * g.normal())});
  }
  return out;
}

std::vector<double> successful_forces(const std::vector<Episode>& e) {
  std::vector<double> v;
  for (const Episode& x : e)
    if (x.success) v.push_back(x.peak_fz_n);
  return v;
}

// Independent W1 for equal-weight samples: the integral of |F^-1 - G^-1| over (0,1), exact on the
// merged breakpoints i/n, j/m (the library integrates |F - G| over x instead).
double w1_reference(std::vector<double> x, std::vector<double> y) {
  std::sort(x.begin(), x.end());
  std::sort(y.begin(), y.end());
  size_t i = 0, j = 0;
  double t = 0.0, sum = 0.0;
  while (i < x.size() && j < y.size()) {
    const double nx = double(i + 1) / double(x.size()), ny = double(j + 1) / double(y.size());
    const double next = std::min(nx, ny);
    sum += (next - t) * std::fabs(x[i] - y[j]);
    t = next;
    if (nx <= next) ++i;
    if (ny <= next) ++j;
  }
  return sum;
}

double median_reference(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string read_text(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Well-formedness of the SVG: every tag closed in order, one root, attributes quoted.
::testing::AssertionResult balanced_xml(const std::string& s) {
  std::vector<std::string> stack;
  size_t pos = 0, roots = 0;
  while ((pos = s.find('<', pos)) != std::string::npos) {
    const size_t end = s.find('>', pos);
    if (end == std::string::npos) return ::testing::AssertionFailure() << "unterminated tag at " << pos;
    const std::string tag = s.substr(pos + 1, end - pos - 1);
    pos = end + 1;
    if (tag.empty()) return ::testing::AssertionFailure() << "empty tag";
    if (tag[0] == '?' || tag[0] == '!') continue;
    if (std::count(tag.begin(), tag.end(), '"') % 2) return ::testing::AssertionFailure() << "odd quotes in <" << tag << ">";
    if (tag[0] == '/') {
      const std::string name = tag.substr(1);
      if (stack.empty() || stack.back() != name)
        return ::testing::AssertionFailure() << "</" << name << "> closes " << (stack.empty() ? "nothing" : stack.back());
      stack.pop_back();
      continue;
    }
    const std::string name = tag.substr(0, tag.find_first_of(" \n\t/"));
    if (stack.empty()) ++roots;
    if (tag.back() != '/') stack.push_back(name);
  }
  if (!stack.empty()) return ::testing::AssertionFailure() << "<" << stack.back() << "> never closed";
  if (roots != 1) return ::testing::AssertionFailure() << roots << " root elements";
  return ::testing::AssertionSuccess();
}

class WassersteinReport : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::current_path() / ("wasserstein_report_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    expert_ = episodes(30, 28, 3.4, 0.6, 1);
    write_file(dir_ / "demos.h5", ipress::data::EpisodeKind::Demos, kEnv, expert_);
  }
  void TearDown() override {
    if (!HasFailure() && std::getenv("IPRESS_KEEP_TEST_OUTPUT") == nullptr) fs::remove_all(dir_);
  }
  std::string command(const std::vector<std::string>& evals, const std::string& out = "report") const {
    std::string c = ipress_binary() + " wasserstein-report --expert " + (dir_ / "demos.h5").string() + " --eval";
    for (const std::string& e : evals) c += " " + (dir_ / e).string();
    return c + " --out " + (dir_ / out).string();
  }
  fs::path dir_;
  std::vector<Episode> expert_;
};

TEST_F(WassersteinReport, NumbersMatchIndependentStatistics) {
  const auto near = episodes(12, 6, 5.9, 1.2, 2);  // closest to the expert
  const auto far = episodes(10, 4, 9.4, 2.0, 3);
  const auto none = episodes(8, 0, 7.0, 1.0, 4);
  write_file(dir_ / "eval_far.h5", ipress::data::EpisodeKind::Rollouts, kEnv, far, "soft sensor", "soft-sensor");
  write_file(dir_ / "eval_near.h5", ipress::data::EpisodeKind::Rollouts, kEnv, near, "deep fusion emb",
             "deep-fusion-embedding");
  write_file(dir_ / "eval_none.h5", ipress::data::EpisodeKind::Rollouts, kEnv, none);  // no policy attrs

  const auto r = run_command(command({"eval_none.h5", "eval_far.h5", "eval_near.h5"}));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("deep fusion emb  SR 50% ["), std::string::npos) << r.output;

  const fs::path out = dir_ / "report";
  for (const char* f : {"report.md", "report.json", "forces.csv", "forces.svg"}) {
    EXPECT_TRUE(fs::is_regular_file(out / f)) << f;
    EXPECT_FALSE(fs::exists(out / (std::string(f) + ".tmp"))) << f;
  }
  const json j = json::parse(read_text(out / "report.json"));
  const auto expert_f = successful_forces(expert_);
  EXPECT_EQ(j["expert"]["episodes"], 30);
  EXPECT_EQ(j["expert"]["successes"], 28);
  EXPECT_NEAR(j["expert"]["peak_fz_n"]["median"].get<double>(), median_reference(expert_f), 1e-12);
  EXPECT_DOUBLE_EQ(j["expert"]["paper"]["median_peak_fz_n"].get<double>(), 3.41);

  // ranked by W: near, far, then the one without successes
  ASSERT_EQ(j["policies"].size(), 3u);
  const json& p0 = j["policies"][0];
  const json& p1 = j["policies"][1];
  const json& p2 = j["policies"][2];
  EXPECT_EQ(p0["name"], "deep fusion emb");
  EXPECT_EQ(p1["name"], "soft sensor");
  EXPECT_EQ(p2["name"], "eval_none");  // file stem when the file names no policy
  EXPECT_EQ(p0["rank"], 1);
  EXPECT_EQ(p1["rank"], 2);
  EXPECT_TRUE(p2["rank"].is_null());

  const std::vector<std::pair<const json*, const std::vector<Episode>*>> rows = {{&p0, &near}, {&p1, &far}};
  for (const auto& [p, eps] : rows) {
    const auto f = successful_forces(*eps);
    EXPECT_EQ((*p)["episodes"].get<int64_t>(), static_cast<int64_t>(eps->size()));
    EXPECT_EQ((*p)["successes"].get<int64_t>(), static_cast<int64_t>(f.size()));
    EXPECT_NEAR((*p)["w1_n"].get<double>(), w1_reference(f, expert_f), 1e-9) << (*p)["name"];
    EXPECT_NEAR((*p)["peak_fz_n"]["median"].get<double>(), median_reference(f), 1e-12);
    EXPECT_NEAR((*p)["success_rate"].get<double>(), double(f.size()) / double(eps->size()), 1e-15);
    const double lo = (*p)["success_ci95"][0], hi = (*p)["success_ci95"][1];
    const double mean = (f.size() + 1.0) / (eps->size() + 2.0);
    EXPECT_LT(lo, mean);
    EXPECT_GT(hi, mean);
  }
  // the paper's numbers come from the strategy
  EXPECT_DOUBLE_EQ(p0["paper"]["w1_n"].get<double>(), 2.5);
  EXPECT_DOUBLE_EQ(p1["paper"]["median_peak_fz_n"].get<double>(), 9.37);
  // 0 successes: W undefined, not NaN; the interval has the closed form of Beta(1, n+1)
  EXPECT_TRUE(p2["w1_n"].is_null());
  EXPECT_TRUE(p2["peak_fz_n"].is_null());
  EXPECT_EQ(p2["successes"], 0);
  EXPECT_NEAR(p2["success_ci95"][0].get<double>(), 1.0 - std::pow(0.975, 1.0 / 9.0), 1e-12);
  EXPECT_NEAR(p2["success_ci95"][1].get<double>(), 1.0 - std::pow(0.025, 1.0 / 9.0), 1e-12);

  const std::string md = read_text(out / "report.md");
  EXPECT_NE(md.find("W undefined (no successful rollouts)"), std::string::npos) << md;
  EXPECT_NE(md.find("| 1 | deep fusion emb | deep-fusion-embedding | 1 | 12 | 50% | 50% ["), std::string::npos) << md;
  for (const std::string& text : {md, read_text(out / "report.json"), read_text(out / "forces.svg")}) {
    // as numbers, not inside words ("provenance")
    EXPECT_FALSE(std::regex_search(text, std::regex(R"(\b(nan|NaN|inf|-inf)\b)"))) << text;
  }

  // forces.csv: the header, then every successful episode, expert first
  std::istringstream csv(read_text(out / "forces.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "policy,condition,training_seed,episode,peak_fz_n");
  std::vector<std::string> lines;
  while (std::getline(csv, line)) lines.push_back(line);
  ASSERT_EQ(lines.size(), expert_f.size() + successful_forces(near).size() + successful_forces(far).size());
  EXPECT_EQ(lines.front().rfind("expert,,,demo_", 0), 0u) << lines.front();
  const double first = std::stod(lines.front().substr(lines.front().rfind(',') + 1));
  EXPECT_EQ(first, expert_f.front());  // %.17g round-trips exactly

  const std::string svg = read_text(out / "forces.svg");
  EXPECT_TRUE(balanced_xml(svg));
  EXPECT_NE(svg.find("<svg"), std::string::npos);
  EXPECT_NE(svg.find("no successful rollouts"), std::string::npos);
  EXPECT_NE(svg.find("peak Fz [N]"), std::string::npos);
  EXPECT_LT(svg.find("expert  SR"), svg.find("deep fusion emb  SR"));  // expert drawn first
  EXPECT_LT(svg.find("deep fusion emb  SR"), svg.find("soft sensor  SR"));

  // same input -> same bytes
  const auto again = run_command(command({"eval_none.h5", "eval_far.h5", "eval_near.h5"}, "report2"));
  ASSERT_EQ(again.exit_code, 0) << again.output;
  for (const char* f : {"report.md", "report.json", "forces.csv", "forces.svg"})
    EXPECT_EQ(read_text(out / f), read_text(dir_ / "report2" / f)) << f;
}

// Several training seeds of one policy: one row each, pooled statistics computed here
// independently, a seed without successes, the paired design detected from the shared evaluation
// seed, and the bad cases (a training seed given twice, one name with two strategies).
TEST_F(WassersteinReport, SeedsOfAPolicyArePooled) {
  const std::vector<std::vector<Episode>> fusion = {episodes(10, 6, 5.0, 1.0, 20), episodes(10, 0, 5.0, 1.0, 21),
                                                    episodes(10, 9, 4.2, 0.8, 22)};
  const std::vector<std::vector<Episode>> soft = {episodes(10, 8, 7.5, 1.5, 23), episodes(10, 7, 8.0, 1.5, 24)};
  std::vector<std::string> files;
  for (size_t k = 0; k < fusion.size(); ++k) {
    files.push_back("eval_fusion_s" + std::to_string(k) + ".h5");
    // a click detector per seed (pipeline --detector-draws)
    write_file(dir_ / files.back(), ipress::data::EpisodeKind::Rollouts, kEnv, fusion[k], "deep-fusion-embedding",
               "deep-fusion-embedding", std::to_string(100 + k), 77, "fnv1a64:d" + std::to_string(k));
  }
  for (size_t k = 0; k < soft.size(); ++k) {
    files.push_back("eval_soft_s" + std::to_string(k) + ".h5");
    write_file(dir_ / files.back(), ipress::data::EpisodeKind::Rollouts, kEnv, soft[k], "soft-sensor", "soft-sensor",
               std::to_string(200 + k), 77, "fnv1a64:shared");
  }
  auto r = run_command(command(files));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const json j = json::parse(read_text(dir_ / "report" / "report.json"));
  ASSERT_EQ(j["policies"].size(), 2u);
  EXPECT_TRUE(j["bootstrap"]["paired"].get<bool>());
  const auto expert_f = successful_forces(expert_);
  const std::vector<std::pair<std::string, const std::vector<std::vector<Episode>>*>> want = {
      {"deep-fusion-embedding", &fusion}, {"soft-sensor", &soft}};
  for (const auto& [name, seeds] : want) {
    const json* row = nullptr;
    for (const json& p : j["policies"])
      if (p["name"] == name) row = &p;
    ASSERT_NE(row, nullptr) << name;
    SCOPED_TRACE(name);
    std::vector<double> pooled, rates;
    int64_t n = 0;
    ASSERT_EQ((*row)["seeds"].size(), seeds->size());
    for (size_t k = 0; k < seeds->size(); ++k) {
      const auto f = successful_forces((*seeds)[k]);
      pooled.insert(pooled.end(), f.begin(), f.end());
      n += static_cast<int64_t>((*seeds)[k].size());
      rates.push_back(double(f.size()) / double((*seeds)[k].size()));
      const json& s = (*row)["seeds"][k];
      EXPECT_EQ(s["successes"].get<size_t>(), f.size());
      if (f.empty()) EXPECT_TRUE(s["w1_n"].is_null());
      else EXPECT_NEAR(s["w1_n"].get<double>(), w1_reference(f, expert_f), 1e-9);
    }
    EXPECT_EQ((*row)["episodes"].get<int64_t>(), n);
    EXPECT_EQ((*row)["successes"].get<size_t>(), pooled.size());
    EXPECT_NEAR((*row)["w1_n"].get<double>(), w1_reference(pooled, expert_f), 1e-9);
    EXPECT_NEAR((*row)["peak_fz_n"]["median"].get<double>(), median_reference(pooled), 1e-12);
    double mean = 0, ss = 0;
    for (double x : rates) mean += x / rates.size();
    for (double x : rates) ss += (x - mean) * (x - mean);
    EXPECT_NEAR((*row)["seed_success_rate"]["mean"].get<double>(), mean, 1e-12);
    EXPECT_NEAR((*row)["seed_success_rate"]["sd"].get<double>(), std::sqrt(ss / (rates.size() - 1)), 1e-12);
    const double lo = (*row)["w1_ci95"][0], hi = (*row)["w1_ci95"][1];
    EXPECT_LE(lo, (*row)["w1_n"].get<double>() + 0.5);
    EXPECT_GT(hi, lo);
  }
  // the two probabilities of one pair add up to 1 (no undefined replicates here: every seed pool
  // has successes in almost all replicates; ties are impossible for continuous forces)
  double p_ab = -1, p_ba = -1;
  for (const json& p : j["pairwise"]) {
    if (p["a"] == "deep-fusion-embedding" && p["b"] == "soft-sensor") p_ab = p["p_a_lower"];
    if (p["a"] == "soft-sensor" && p["b"] == "deep-fusion-embedding") p_ba = p["p_a_lower"];
  }
  EXPECT_NEAR(p_ab + p_ba, 1.0, 1e-12);
  EXPECT_GT(p_ab, 0.9);  // fusion presses at ~4.6 N against soft-sensor's ~7.7 N, the expert at 3.4 N
  const std::string md = read_text(dir_ / "report" / "report.md");
  EXPECT_NE(md.find("| 1 | deep-fusion-embedding | deep-fusion-embedding | 3 | 30 | 60% / 0% / 90% | 50% ["), std::string::npos)
      << md;
  // Which ASTs the seeds heard: one per seed for fusion, one shared by soft-sensor's; the text
  // says whose spread includes the detector's draw.
  for (const json& p : j["policies"]) {
    const bool fused = p["name"] == "deep-fusion-embedding";
    EXPECT_EQ(p["asts"].get<int64_t>(), fused ? 3 : 1) << p["name"];
    EXPECT_EQ(p["seeds"][1]["ast_hash"], fused ? "fnv1a64:d1" : "fnv1a64:shared") << p["name"];
  }
  EXPECT_NE(md.find("The seeds of deep-fusion-embedding heard their own click detector (3 ASTs"), std::string::npos)
      << md;
  EXPECT_EQ(md.find("the same AST, so the intervals are conditional"), std::string::npos) << md;
  r = run_command(command({files[3], files[4]}, "report_shared"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(read_text(dir_ / "report_shared" / "report.md").find("the same AST, so the intervals are conditional"),
            std::string::npos);
  EXPECT_NE(read_text(dir_ / "report" / "report.json").find("seeds x start poses"), std::string::npos);
  EXPECT_NE(md.find("resampling start poses jointly across policies (paired design)"), std::string::npos) << md;
  const std::string svg = read_text(dir_ / "report" / "forces.svg");
  EXPECT_NE(svg.find("seed 3"), std::string::npos);  // the legend of the seeds' markers
  EXPECT_TRUE(balanced_xml(svg));

  // the same training seed twice in one row
  write_file(dir_ / "eval_dup.h5", ipress::data::EpisodeKind::Rollouts, kEnv, fusion[0], "deep-fusion-embedding",
             "deep-fusion-embedding", "101", 77);
  r = run_command(command({files[0], files[1], "eval_dup.h5"}, "report_dup"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("two evaluations of training seed 101"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "report_dup"));
  // one name, two strategies
  write_file(dir_ / "eval_other.h5", ipress::data::EpisodeKind::Rollouts, kEnv, fusion[0], "deep-fusion-embedding",
             "soft-sensor", "999", 77);
  r = run_command(command({files[0], "eval_other.h5"}, "report_mixed"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("with strategy 'soft-sensor'"), std::string::npos) << r.output;
  // another evaluation seed: the comparison is no longer paired
  write_file(dir_ / "eval_soft_other_poses.h5", ipress::data::EpisodeKind::Rollouts, kEnv, soft[0], "soft-sensor",
             "soft-sensor", "300", 78);
  r = run_command(command({files[0], "eval_soft_other_poses.h5"}, "report_unpaired"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(json::parse(read_text(dir_ / "report_unpaired" / "report.json"))["bootstrap"]["paired"].get<bool>());
}

TEST_F(WassersteinReport, OtherCellConfigurationIsRejected) {
  write_file(dir_ / "eval_ok.h5", ipress::data::EpisodeKind::Rollouts, kEnv, episodes(5, 3, 6.0, 1.0, 5));
  write_file(dir_ / "eval_other.h5", ipress::data::EpisodeKind::Rollouts, kOtherEnv, episodes(5, 3, 6.0, 1.0, 6));
  const auto r = run_command(command({"eval_ok.h5", "eval_other.h5"}));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("eval_other.h5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("demos.h5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("cell configuration"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("/button/actuation_force_n"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "report" / "report.json"));
}

TEST_F(WassersteinReport, OnlyTheCellPartOfTheEnvMustMatch) {
  const std::string env = R"({"cell":{"button_type":"tactile_12mm","force_limit_n":30},"expert":{"descent_mps":0.006}})";
  const std::string other_expert = R"({"cell":{"button_type":"tactile_12mm","force_limit_n":30},"expert":{"descent_mps":0.004}})";
  const std::string other_cell = R"({"cell":{"button_type":"arcade_24mm","force_limit_n":30},"expert":{"descent_mps":0.006}})";
  write_file(dir_ / "demos.h5", ipress::data::EpisodeKind::Demos, env, expert_);
  write_file(dir_ / "eval_a.h5", ipress::data::EpisodeKind::Rollouts, other_expert, episodes(5, 3, 6.0, 1.0, 10));
  write_file(dir_ / "eval_b.h5", ipress::data::EpisodeKind::Rollouts, other_cell, episodes(5, 3, 6.0, 1.0, 11));
  auto r = run_command(command({"eval_a.h5"}));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  r = run_command(command({"eval_a.h5", "eval_b.h5"}, "report_b"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("eval_b.h5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("/cell/button_type"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "report_b"));
}

TEST_F(WassersteinReport, NonIpressFilesAndWrongKindsAreRejected) {
  {
    h5::File f = h5::File::create((dir_ / "plain.h5").string());
    f.require_group("something");
    f.close();
  }
  std::ofstream(dir_ / "text.h5") << "not hdf5 at all\n";
  write_file(dir_ / "eval_ok.h5", ipress::data::EpisodeKind::Rollouts, kEnv, episodes(5, 3, 6.0, 1.0, 7));

  auto r = run_command(command({"plain.h5"}));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("plain.h5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("not an ipress"), std::string::npos) << r.output;

  r = run_command(command({"text.h5"}));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("text.h5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("not an HDF5 file"), std::string::npos) << r.output;

  r = run_command(command({"missing.h5"}));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("missing.h5"), std::string::npos) << r.output;

  // the demonstrations given as an evaluation, and an evaluation given as the expert
  r = run_command(command({"../" + dir_.filename().string() + "/demos.h5"}));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("expected 'rollouts'"), std::string::npos) << r.output;
  r = run_command(ipress_binary() + " wasserstein-report --expert " + (dir_ / "eval_ok.h5").string() + " --eval " +
                  (dir_ / "eval_ok.h5").string() + " --out " + (dir_ / "report").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("expected 'demos'"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "report" / "report.json"));
}

TEST_F(WassersteinReport, UnwritableOutputIsAnError) {
  write_file(dir_ / "eval_ok.h5", ipress::data::EpisodeKind::Rollouts, kEnv, episodes(5, 3, 6.0, 1.0, 12));
  std::ofstream(dir_ / "a_file") << "x\n";
  const auto r = run_command(command({"eval_ok.h5"}, "a_file/report"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("a_file/report"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("cannot create the output directory"), std::string::npos) << r.output;
}

TEST_F(WassersteinReport, ExpertWithoutSuccessesIsAnError) {
  write_file(dir_ / "demos.h5", ipress::data::EpisodeKind::Demos, kEnv, episodes(4, 0, 3.0, 0.5, 8));
  write_file(dir_ / "eval_ok.h5", ipress::data::EpisodeKind::Rollouts, kEnv, episodes(5, 3, 6.0, 1.0, 9));
  const auto r = run_command(command({"eval_ok.h5"}));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("no successful demonstration"), std::string::npos) << r.output;
}

}  // namespace
