// eval/report.h text outputs on a hand-made Report (reading files and ranking are covered by
// tests/integration/wasserstein_report_test.cpp).
#include "ipress/eval/report.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

namespace {

using namespace ipress;
using namespace ipress::eval;

PolicyResult row(const std::string& name, const std::string& strategy, std::vector<double> f, int64_t n) {
  PolicyResult r;
  r.name = name;
  r.strategy = strategy;
  r.file = name + ".h5";
  for (size_t i = 0; i < f.size(); ++i) r.episodes.push_back("rollout_" + std::to_string(i));
  r.peak_fz_n = f;
  r.success = success_rate(static_cast<int64_t>(f.size()), n);
  if (!f.empty()) r.forces = summarize(f);
  r.paper = paper_numbers(strategy);
  return r;
}

// A policy of one seed whose file row is `r`.
StrategyRow single(PolicyResult r) {
  StrategyRow s;
  s.name = r.name;
  s.strategy = r.strategy;
  s.success = r.success;
  s.seed_success = seed_spread({r.success.rate});
  s.peak_fz_n = r.peak_fz_n;
  s.peak_seed.assign(r.peak_fz_n.size(), 0);
  s.forces = r.forces;
  s.w1_n = r.w1_n;
  if (r.w1_n) s.seed_w1 = seed_spread({*r.w1_n});
  s.pressed = r.pressed;
  s.protective_stops = r.protective_stops;
  s.timeouts = r.timeouts;
  s.input = r.input;
  s.paper = r.paper;
  s.seeds = {r};
  return s;
}

Report sample_report() {
  Report rep;
  rep.expert = row("expert", "expert", {3.0, 3.5, 4.0}, 3);
  rep.expert.episodes = {"demo_0", "demo_1", "demo_2"};
  rep.expert.pressed = 3;
  PolicyResult fusion = row("fusion, v2", "deep-fusion-logits", {5.0, 6.0}, 4);
  fusion.w1_n = 2.25;
  fusion.pressed = 3;
  fusion.protective_stops = 1;
  fusion.timeouts = 1;
  fusion.training_seed = "17";
  rep.policies.push_back(single(fusion));
  rep.policies.back().w1_ci95 = std::make_pair(1.5, 3.25);
  PolicyResult broken = row("broken", "", {}, 5);
  broken.timeouts = 5;
  broken.input = {"predicted_state", 1, 4, 0, 0, 0.0};
  rep.policies.push_back(single(broken));
  rep.prob_lower = {{0.5, 0.875}, {0.125, 0.5}};
  rep.paired = true;
  rep.bootstrap_replicates = 8;
  rep.bootstrap_seed = 3;
  rep.provenance = {{"commit", "abc123"}, {"command", "ipress pipeline --seeds 1"}};
  // another condition of the fusion policy
  PolicyResult late = row("fusion, v2", "deep-fusion-logits", {7.0}, 4);
  late.condition = "audio latency 300 ms";
  late.audio_latency_ms = 300;
  late.audio_latency_effective_ms = 300;
  late.w1_n = 3.5;
  rep.conditions.push_back(single(late));
  rep.conditions.back().condition = late.condition;
  return rep;
}

TEST(EvalReport, PaperNumbers) {
  EXPECT_DOUBLE_EQ(paper_numbers("expert")->median_peak_fz_n, 3.41);
  EXPECT_FALSE(paper_numbers("expert")->w1_n.has_value());
  EXPECT_DOUBLE_EQ(*paper_numbers("generic-embedding")->w1_n, 4.6);
  EXPECT_DOUBLE_EQ(paper_numbers("generic-embedding")->median_peak_fz_n, 6.98);
  EXPECT_DOUBLE_EQ(*paper_numbers("deep-fusion-embedding")->w1_n, 2.5);
  EXPECT_DOUBLE_EQ(paper_numbers("deep-fusion-embedding")->median_peak_fz_n, 5.87);
  EXPECT_DOUBLE_EQ(*paper_numbers("deep-fusion-logits")->w1_n, 2.8);
  EXPECT_DOUBLE_EQ(paper_numbers("deep-fusion-logits")->median_peak_fz_n, 5.95);
  EXPECT_DOUBLE_EQ(*paper_numbers("soft-sensor")->w1_n, 5.0);
  EXPECT_DOUBLE_EQ(paper_numbers("soft-sensor")->median_peak_fz_n, 9.37);
  EXPECT_EQ(paper_numbers("soft-sensor")->success_rate, "45-55 %");
  EXPECT_FALSE(paper_numbers("oracle").has_value());
}

TEST(EvalReport, JsonHasNullsNotNaN) {
  const auto j = nlohmann::json::parse(report_json(sample_report()));
  EXPECT_EQ(j["expert"]["successes"], 3);
  EXPECT_DOUBLE_EQ(j["expert"]["peak_fz_n"]["median"].get<double>(), 3.5);
  EXPECT_EQ(j["policies"][0]["rank"], 1);
  EXPECT_DOUBLE_EQ(j["policies"][0]["w1_n"].get<double>(), 2.25);
  EXPECT_DOUBLE_EQ(j["policies"][0]["paper"]["w1_n"].get<double>(), 2.8);
  EXPECT_TRUE(j["policies"][1]["rank"].is_null());
  EXPECT_TRUE(j["policies"][1]["w1_n"].is_null());
  EXPECT_TRUE(j["policies"][1]["peak_fz_n"].is_null());
  EXPECT_TRUE(j["policies"][1]["paper"].is_null());
  EXPECT_EQ(j["policies"][1]["w1_note"], "W undefined (no successful rollouts)");
  EXPECT_EQ(j["policies"][0]["pressed"], 3);
  EXPECT_EQ(j["policies"][0]["protective_stops"], 1);
  EXPECT_EQ(j["policies"][0]["timeouts"], 1);
  EXPECT_TRUE(j["policies"][0]["click_detector"].is_null());  // received logits, not the state
  EXPECT_EQ(j["policies"][1]["click_detector"]["early_positive"], 4);
  EXPECT_EQ(j["policies"][1]["click_detector"]["detected"], 0);
  // the study's additions
  EXPECT_EQ(j["version"], 2);
  EXPECT_EQ(j["provenance"]["commit"], "abc123");
  EXPECT_DOUBLE_EQ(j["policies"][0]["w1_ci95"][1].get<double>(), 3.25);
  EXPECT_TRUE(j["policies"][1]["w1_ci95"].is_null());
  EXPECT_EQ(j["policies"][0]["seeds"][0]["training_seed"], "17");
  EXPECT_TRUE(j["bootstrap"]["paired"].get<bool>());
  ASSERT_EQ(j["pairwise"].size(), 2u);
  EXPECT_EQ(j["pairwise"][0]["a"], "fusion, v2");
  EXPECT_DOUBLE_EQ(j["pairwise"][0]["p_a_lower"].get<double>(), 0.875);
  ASSERT_EQ(j["conditions"].size(), 1u);
  EXPECT_EQ(j["conditions"][0]["condition"], "audio latency 300 ms");
  EXPECT_DOUBLE_EQ(j["conditions"][0]["seeds"][0]["audio_latency_effective_ms"].get<double>(), 300.0);
}

TEST(EvalReport, MarkdownAndCsv) {
  const Report rep = sample_report();
  const std::string md = report_markdown(rep);
  EXPECT_NE(md.find("| - | expert | demonstrations | - | 3 | - | 100% ["), std::string::npos) << md;
  EXPECT_NE(md.find("| 1 | fusion, v2 | deep-fusion-logits | 1 | 4 | 50% | 50% [15,85] | 50 % | 3 | 1 | 1 | 5.50 | "
                    "2.2 | 2.25 [1.50, 3.25] | 5.95 | 2.8 | 45-55 % |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| - | broken | - | 1 | 5 | 0% | 0% [0,"), std::string::npos) << md;
  EXPECT_NE(md.find("- commit: abc123\n"), std::string::npos) << md;
  EXPECT_EQ(md.find("P(W lower than the next)"), std::string::npos) << md;  // one ranked policy: no ranking to state
  EXPECT_NE(md.find("| fusion, v2 | audio latency 300 ms | 300 ms (effective 300.0) | 1 | 25% | 25% ["), std::string::npos) << md;
  EXPECT_NE(md.find("| fusion, v2 | main | - | 1 | 50% | 50% [15,85] | 5.50 | 2.25 [1.50, 3.25] |"), std::string::npos) << md;
  EXPECT_NE(md.find("Sommerfeld & Munk 2016"), std::string::npos);
  EXPECT_NE(md.find("- broken: the click detector it received in place of the button state was positive before the "
                    "press in 4 of 5 rollouts; 0 of 0 presses detected"),
            std::string::npos)
      << md;
  EXPECT_EQ(md.find("- fusion, v2: the click detector"), std::string::npos) << md;
  EXPECT_NE(md.find("W undefined (no successful rollouts)"), std::string::npos);
  EXPECT_EQ(md.find("nan"), std::string::npos);
  const std::string csv = forces_csv(rep);
  EXPECT_EQ(csv,
            "policy,condition,training_seed,episode,peak_fz_n\n"
            "expert,,,demo_0,3\nexpert,,,demo_1,3.5\nexpert,,,demo_2,4\n"
            "\"fusion, v2\",,17,rollout_0,5\n\"fusion, v2\",,17,rollout_1,6\n"
            "\"fusion, v2\",audio latency 300 ms,,rollout_0,7\n");
  const std::string summary = report_summary(rep);
  EXPECT_NE(summary.find("fusion, v2  SR 50% [15,85]  W=2.2 N"), std::string::npos) << summary;
  EXPECT_NE(summary.find("broken  SR 0% [0,"), std::string::npos) << summary;
}

}  // namespace
