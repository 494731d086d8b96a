#include "ipress/eval/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <system_error>

#include "ipress/base/error.h"
#include "ipress/data/dataset.h"
#include "ipress/data/hdf5.h"
#include "ipress/eval/force_plot.h"
#include "ipress/eval/rollouts.h"
#include "ipress/eval/sweep_plot.h"

namespace ipress::eval {
namespace {

namespace fs = std::filesystem;
namespace h5 = ipress::data::h5;
using nlohmann::json;

constexpr const char* kUndefinedW = "W undefined (no successful rollouts)";

struct FileContents {
  PolicyResult row;
  std::string env;  // /data attr "env"
};

FileContents read_file(const std::string& path, data::EpisodeKind expected) {
  // The reader checks HDF5, ipress, schema version and the /data attributes, with its own messages.
  const data::DatasetReader reader(path);
  if (reader.info().kind != expected)
    throw Error(path + ": an ipress file of kind '" + data::kind_name(reader.info().kind) + "', expected '" +
                data::kind_name(expected) + "' (" +
                (expected == data::EpisodeKind::Demos ? "the expert's demonstrations, from ipress collect"
                                                      : "policy rollouts, from ipress evaluate") +
                ")");
  if (reader.episodes().empty())
    throw Error(path + ": no episodes (/data/" + data::episode_prefix(expected) + "_<i> groups)");

  FileContents out;
  out.env = reader.info().env_json;
  PolicyResult& r = out.row;
  r.file = path;
  for (const std::string& name : reader.episodes()) {
    const data::EpisodeMeta m = reader.meta(name);
    r.pressed += m.pressed ? 1 : 0;
    r.protective_stops += m.protective_stop ? 1 : 0;
    r.timeouts += m.timeout ? 1 : 0;
    r.outcomes.success.push_back(m.success ? 1 : 0);
    r.outcomes.peak_fz_n.push_back(m.peak_fz_n);
    if (!m.success) continue;
    if (!std::isfinite(m.peak_fz_n)) throw Error(path + ": /data/" + name + ": peak_fz is not finite");
    r.episodes.push_back(name);
    r.peak_fz_n.push_back(m.peak_fz_n);
  }
  r.success = success_rate(static_cast<int64_t>(r.episodes.size()), static_cast<int64_t>(reader.episodes().size()));
  if (!r.peak_fz_n.empty()) r.forces = summarize(r.peak_fz_n);
  const h5::Group data = reader.file().open_group("data");
  if (data.has_attr("policy")) r.name = data.attr_string("policy");
  if (r.name.empty()) r.name = fs::path(path).stem().string();
  if (data.has_attr("strategy")) r.strategy = data.attr_string("strategy");
  if (expected == data::EpisodeKind::Rollouts) {
    r.input = data::score_policy_input(reader);
    if (data.has_attr("training_seed")) r.training_seed = data.attr_string("training_seed");
    // the AST's content hash, from the evaluation's identity (its "policy", eval/rollouts.h)
    if (data.has_attr("run_identity")) {
      const json id = json::parse(data.attr_string("run_identity"), nullptr, /*allow_exceptions=*/false);
      if (id.is_object() && id.contains("policy") && id["policy"].is_string())
        r.ast_hash = identity_ast_hash(id["policy"].get<std::string>());
    }
    if (data.has_attr("condition")) r.condition = data.attr_string("condition");
    if (data.has_attr("seed")) r.eval_seed = data.attr_uint("seed");
    if (data.has_attr("audio_latency_ms")) r.audio_latency_ms = data.attr_double("audio_latency_ms");
    if (data.has_attr("audio_latency_effective_ms"))
      r.audio_latency_effective_ms = data.attr_double("audio_latency_effective_ms");
  }
  return out;
}

// Differences between the cell configurations of two env JSON texts, as JSON-pointer paths
// ("/cell/button/actuation_force_n"). The env holds the cell under "cell" and the expert's
// parameters under "expert" (SCHEMA.md); only the cell must match, since rollouts come from a
// policy, not the expert. An env without "cell" is compared whole.
// Whether an env (the /data attr) describes the real cell (kind "real_cell", runs/real_cell_runs.h).
bool env_is_real(const std::string& env) {
  const json j = json::parse(env, nullptr, false);
  return j.is_object() && j.contains("kind") && j["kind"] == "real_cell";
}

std::vector<std::string> env_differences(const std::string& a, const std::string& b) {
  json ja, jb;
  try {
    ja = json::parse(a);
    jb = json::parse(b);
  } catch (const json::exception&) {
    return a == b ? std::vector<std::string>{} : std::vector<std::string>{"(env is not JSON; texts differ)"};
  }
  std::string prefix;
  // the real cell's env (runs/real_cell_runs.h) holds its configuration under "real_cell"
  for (const char* member : {"cell", "real_cell"})
    if (prefix.empty() && ja.is_object() && jb.is_object() && ja.contains(member) && jb.contains(member)) {
      ja = json(ja[member]);
      jb = json(jb[member]);
      prefix = std::string("/") + member;
    }
  std::vector<std::string> paths;
  for (const json& op : json::diff(ja, jb)) paths.push_back(prefix + op.at("path").get<std::string>());
  return paths;
}

std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

std::string percent(double rate) { return std::to_string(static_cast<int>(std::lround(100 * rate))) + "%"; }

std::string figure_label(const PolicyResult& r, bool is_expert) {
  std::string label = r.name + "  SR " + format_success_rate(r.success);
  if (is_expert) return label;
  return label + (r.w1_n ? "  W=" + fixed(*r.w1_n, 1) + " N" : "  W undefined");
}

std::string figure_label(const StrategyRow& r) {
  std::string label = r.name + (r.condition.empty() ? "" : " (" + r.condition + ")") + "  SR " +
                      format_success_rate(r.success);
  if (r.seeds.size() > 1) label += " over " + std::to_string(r.seeds.size()) + " seeds";
  return label + (r.w1_n ? "  W=" + fixed(*r.w1_n, 1) + " N" : "  W undefined");
}

json summary_json(const std::optional<SampleSummary>& s) {
  if (!s) return nullptr;
  return {{"n", s->n}, {"min", s->min}, {"q1", s->q1}, {"median", s->median},
          {"q3", s->q3}, {"max", s->max}, {"mean", s->mean}};
}

json success_json(const SuccessRate& s) {
  return {{"episodes", s.trials}, {"successes", s.successes}, {"success_rate", s.rate},
          {"success_ci95", {s.lower, s.upper}}, {"success_posterior_mean", s.posterior_mean}};
}

json detector_json(const data::PolicyInputScore& in) {
  if (!in.scores_detector()) return nullptr;
  return {{"early_positive", in.early_positive}, {"detected", in.detected}, {"missed", in.missed},
          {"latency_median_steps", in.latency_median_steps}};
}

json paper_json(const std::optional<PaperNumbers>& p) {
  if (!p) return nullptr;
  return {{"median_peak_fz_n", p->median_peak_fz_n}, {"w1_n", p->w1_n ? json(*p->w1_n) : json(nullptr)},
          {"success_rate", p->success_rate.empty() ? json(nullptr) : json(p->success_rate)}};
}

json opt_json(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }

json row_json(const PolicyResult& r) {
  json j = {{"name", r.name}, {"strategy", r.strategy}, {"file", r.file}};
  j.update(success_json(r.success));
  j["pressed"] = r.pressed;
  j["protective_stops"] = r.protective_stops;
  j["timeouts"] = r.timeouts;
  j["peak_fz_n"] = summary_json(r.forces);
  j["click_detector"] = detector_json(r.input);
  j["paper"] = paper_json(r.paper);
  if (r.strategy != "expert") {
    j["training_seed"] = r.training_seed.empty() ? json(nullptr) : json(r.training_seed);
    j["ast_hash"] = r.ast_hash.empty() ? json(nullptr) : json(r.ast_hash);
    j["condition"] = r.condition;
    j["eval_seed"] = r.eval_seed ? json(*r.eval_seed) : json(nullptr);
    j["audio_latency_ms"] = opt_json(r.audio_latency_ms);
    j["audio_latency_effective_ms"] = opt_json(r.audio_latency_effective_ms);
    j["w1_n"] = opt_json(r.w1_n);
  }
  return j;
}

json spread_json(const SeedSpread& s) { return {{"mean", s.mean}, {"sd", s.sd}, {"n", s.n}}; }

json strategy_json(const StrategyRow& r) {
  json j = {{"name", r.name}, {"strategy", r.strategy}, {"condition", r.condition}};
  json files = json::array();
  for (const PolicyResult& s : r.seeds) files.push_back(s.file);
  j["files"] = files;
  j.update(success_json(r.success));
  j["pressed"] = r.pressed;
  j["protective_stops"] = r.protective_stops;
  j["timeouts"] = r.timeouts;
  j["peak_fz_n"] = summary_json(r.forces);
  j["click_detector"] = detector_json(r.input);
  j["paper"] = paper_json(r.paper);
  j["w1_n"] = opt_json(r.w1_n);
  if (!r.w1_n) j["w1_note"] = kUndefinedW;
  j["w1_ci95"] = r.w1_ci95 ? json({r.w1_ci95->first, r.w1_ci95->second}) : json(nullptr);
  j["w1_undefined_replicates"] = r.w1_undefined_replicates;
  j["asts"] = r.asts;
  j["seed_success_rate"] = spread_json(r.seed_success);
  j["seed_w1_n"] = spread_json(r.seed_w1);
  json seeds = json::array();
  for (const PolicyResult& s : r.seeds) seeds.push_back(row_json(s));
  j["seeds"] = seeds;
  return j;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

// Writes every file under "<name>.tmp" first and renames them only when all are complete, so a
// failure leaves no new output at the final names (and removes its temporary files).
void write_all_atomically(const std::vector<std::pair<fs::path, std::string>>& files) {
  std::vector<fs::path> tmps;
  auto cleanup = [&tmps]() {
    std::error_code ec;
    for (const fs::path& t : tmps) fs::remove(t, ec);
  };
  for (const auto& [path, text] : files) {
    const fs::path tmp = path.string() + ".tmp";
    tmps.push_back(tmp);
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (f) f.write(text.data(), static_cast<std::streamsize>(text.size()));
    if (f) f.flush();
    if (!f) {
      cleanup();
      throw Error(tmp.string() + ": cannot write");
    }
  }
  for (size_t i = 0; i < files.size(); ++i) {
    std::error_code ec;
    fs::rename(tmps[i], files[i].first, ec);
    if (ec) {
      cleanup();
      throw Error(files[i].first.string() + ": cannot rename the temporary file into place: " + ec.message());
    }
  }
}


// The rows of one (name, condition): per-seed W1, pooled statistics (the bootstrap comes later).
StrategyRow make_row(std::vector<PolicyResult> seeds, const PolicyResult& expert) {
  StrategyRow row;
  row.name = seeds.front().name;
  row.condition = seeds.front().condition;
  row.strategy = seeds.front().strategy;
  int64_t successes = 0, trials = 0;
  std::vector<double> rates, ws, latencies;
  for (size_t k = 0; k < seeds.size(); ++k) {
    PolicyResult& s = seeds[k];
    if (s.strategy != row.strategy)
      throw Error(s.file + ": an evaluation of policy '" + row.name + "' with strategy '" + s.strategy + "', but " +
                  seeds.front().file + " has '" + row.strategy + "' (give other policy names with evaluate --name)");
    for (size_t j = 0; j < k; ++j)
      if (!s.training_seed.empty() && s.training_seed == seeds[j].training_seed)
        throw Error(s.file + " and " + seeds[j].file + ": two evaluations of training seed " + s.training_seed +
                    " of policy '" + row.name + "'" + (row.condition.empty() ? "" : " (" + row.condition + ")"));
    if (!s.peak_fz_n.empty()) s.w1_n = wasserstein_1d(s.peak_fz_n, expert.peak_fz_n);
    successes += s.success.successes;
    trials += s.success.trials;
    rates.push_back(s.success.rate);
    if (s.w1_n) ws.push_back(*s.w1_n);
    row.pressed += s.pressed;
    row.protective_stops += s.protective_stops;
    row.timeouts += s.timeouts;
    for (double f : s.peak_fz_n) {
      row.peak_fz_n.push_back(f);
      row.peak_seed.push_back(static_cast<int>(k));
    }
    if (s.input.scores_detector()) {
      row.input.kind = s.input.kind;
      row.input.dim = s.input.dim;
      row.input.early_positive += s.input.early_positive;
      row.input.detected += s.input.detected;
      row.input.missed += s.input.missed;
      if (s.input.detected > 0) latencies.push_back(s.input.latency_median_steps);
    }
  }
  if (!latencies.empty()) row.input.latency_median_steps = quantile(latencies, 0.5);
  row.success = success_rate(successes, trials);
  row.seed_success = seed_spread(rates);
  row.seed_w1 = seed_spread(ws);
  std::set<std::string> asts;
  for (const PolicyResult& s : seeds)
    if (!s.ast_hash.empty()) asts.insert(s.ast_hash);
  row.asts = static_cast<int64_t>(asts.size());
  if (!row.peak_fz_n.empty()) {
    row.forces = summarize(row.peak_fz_n);
    row.w1_n = wasserstein_1d(row.peak_fz_n, expert.peak_fz_n);
  }
  row.paper = paper_numbers(row.strategy);
  row.seeds = std::move(seeds);
  return row;
}

std::vector<StrategyOutcomes> outcomes_of(const std::vector<StrategyRow>& rows) {
  std::vector<StrategyOutcomes> out;
  for (const StrategyRow& r : rows) {
    StrategyOutcomes s;
    for (const PolicyResult& seed : r.seeds) s.push_back(seed.outcomes);
    out.push_back(std::move(s));
  }
  return out;
}

// Paired when every evaluation of the rows names the same evaluation seed and rollout count.
bool rows_paired(const std::vector<StrategyRow>& rows) {
  std::optional<uint64_t> seed;
  int64_t n = -1;
  for (const StrategyRow& r : rows)
    for (const PolicyResult& s : r.seeds) {
      if (!s.eval_seed) return false;
      if (seed && *seed != *s.eval_seed) return false;
      if (n >= 0 && n != s.success.trials) return false;
      seed = s.eval_seed;
      n = s.success.trials;
    }
  return true;
}

// The joint bootstrap of the rows: their W1 intervals, and the pairwise matrix if asked for.
void bootstrap_rows(std::vector<StrategyRow>& rows, const PolicyResult& expert, const ReportOptions& o, bool paired,
                    std::vector<std::vector<double>>* prob) {
  if (rows.empty()) return;
  BootstrapOptions b;
  b.replicates = o.bootstrap_replicates;
  b.paired = paired;
  GeneratorIndexSource source(o.bootstrap_seed);
  const StudyBootstrap boot = bootstrap_study(outcomes_of(rows), expert.peak_fz_n, b, source);
  for (size_t k = 0; k < rows.size(); ++k) {
    rows[k].w1_ci95 = boot.interval[k];
    rows[k].w1_undefined_replicates = boot.undefined[k];
  }
  if (!prob) return;
  prob->assign(rows.size(), std::vector<double>(rows.size(), 0.5));
  for (size_t a = 0; a < rows.size(); ++a)
    for (size_t c = 0; c < rows.size(); ++c) (*prob)[a][c] = boot.prob_lower(a, c);
}

std::string w_interval(const StrategyRow& r) {
  if (!r.w1_n) return kUndefinedW;
  std::string s = fixed(*r.w1_n, 2);
  if (r.w1_ci95) s += " [" + fixed(r.w1_ci95->first, 2) + ", " + fixed(r.w1_ci95->second, 2) + "]";
  return s;
}

std::string per_seed(const StrategyRow& r, bool w) {
  std::string out;
  for (const PolicyResult& s : r.seeds) {
    if (!out.empty()) out += " / ";
    out += w ? (s.w1_n ? fixed(*s.w1_n, 1) : std::string("-")) : percent(s.success.rate);
  }
  return out;
}

std::string spread_text(const SeedSpread& s, double scale, int digits, const char* unit) {
  if (s.n == 0) return "-";
  if (s.n == 1) return fixed(scale * s.mean, digits) + unit;
  return fixed(scale * s.mean, digits) + " +- " + fixed(scale * s.sd, digits) + unit;
}

std::string paper_cols(const std::optional<PaperNumbers>& p) {
  if (!p) return "| - | - | - |";
  return "| " + fixed(p->median_peak_fz_n, 2) + " | " + (p->w1_n ? fixed(*p->w1_n, 1) : "-") + " | " +
         (p->success_rate.empty() ? "-" : p->success_rate) + " |";
}

std::string latency_text(const StrategyRow& r) {
  const PolicyResult& s = r.seeds.front();
  if (!s.audio_latency_ms) return "-";
  std::string t = fixed(*s.audio_latency_ms, 0) + " ms";
  if (s.audio_latency_effective_ms) t += " (effective " + fixed(*s.audio_latency_effective_ms, 1) + ")";
  return t;
}

SweepPoint sweep_point(const StrategyRow& r) {
  SweepPoint q;
  const PolicyResult& s = r.seeds.front();
  q.latency_ms = s.audio_latency_effective_ms.value_or(s.audio_latency_ms.value_or(0.0));
  q.success = r.success.rate;
  q.success_lo = r.success.lower;
  q.success_hi = r.success.upper;
  q.w1 = r.w1_n;
  if (r.w1_ci95) q.w1_lo = r.w1_ci95->first, q.w1_hi = r.w1_ci95->second;
  return q;
}

// The sweep figure's series: per strategy with conditions, its main row and the conditions at
// other latencies as the line, the conditions at the main latency (a weaker detector) hollow.
std::vector<SweepSeries> sweep_series(const Report& report) {
  std::vector<SweepSeries> out;
  for (const StrategyRow& main : report.policies) {
    SweepSeries s;
    s.name = main.name;
    const std::optional<double> main_latency = main.seeds.front().audio_latency_ms;
    for (const StrategyRow& c : report.conditions) {
      if (c.name != main.name) continue;
      const std::optional<double> lat = c.seeds.front().audio_latency_ms;
      if (!lat) continue;
      if (main_latency && *lat == *main_latency) {
        s.others.push_back(sweep_point(c));
        s.others_label = c.condition;
      } else {
        s.points.push_back(sweep_point(c));
      }
    }
    if (s.points.empty() && s.others.empty()) continue;
    if (main_latency) s.points.push_back(sweep_point(main));
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace

int64_t Report::seeds_max() const {
  size_t n = 0;
  for (const StrategyRow& r : policies) n = std::max(n, r.seeds.size());
  for (const StrategyRow& r : conditions) n = std::max(n, r.seeds.size());
  return static_cast<int64_t>(n);
}

std::optional<PaperNumbers> paper_numbers(const std::string& strategy) {
  // Section V of the paper; the success rates are given as a range for all policies.
  static const std::map<std::string, PaperNumbers> kPaper = {
      {"expert", {3.41, std::nullopt, ""}},  // the paper gives no SR for the demonstrations
      {"generic-embedding", {6.98, 4.6, "45-55 %"}},
      {"deep-fusion-embedding", {5.87, 2.5, "45-55 %"}},
      {"deep-fusion-logits", {5.95, 2.8, "45-55 %"}},
      {"soft-sensor", {9.37, 5.0, "45-55 %"}},
  };
  const auto it = kPaper.find(strategy);
  if (it == kPaper.end()) return std::nullopt;
  return it->second;
}

PolicyResult read_policy_result(const std::string& path, bool expert) {
  return read_file(path, expert ? data::EpisodeKind::Demos : data::EpisodeKind::Rollouts).row;
}

Report build_report(const std::string& expert_path, const std::vector<std::string>& eval_paths,
                    const ReportOptions& options) {
  if (eval_paths.empty()) throw Error("wasserstein-report: no evaluation files given");
  FileContents expert = read_file(expert_path, data::EpisodeKind::Demos);
  Report report;
  report.expert = std::move(expert.row);
  report.expert.name = "expert";
  report.expert.strategy = "expert";
  report.expert.paper = paper_numbers("expert");
  report.provenance = options.provenance;
  report.bootstrap_replicates = options.bootstrap_replicates;
  report.bootstrap_seed = options.bootstrap_seed;
  if (report.expert.peak_fz_n.empty())
    throw Error(expert_path + ": no successful demonstration, so the expert's force distribution is empty");

  // Group the files by (policy name, condition), in order of first appearance.
  std::vector<std::vector<PolicyResult>> groups;
  for (const std::string& path : eval_paths) {
    FileContents e = read_file(path, data::EpisodeKind::Rollouts);
    if (env_is_real(expert.env) != env_is_real(e.env))
      throw Error(path + ": made in the " + (env_is_real(e.env) ? "real" : "simulated") + " cell, but the expert dataset " +
                  expert_path + " in the " + (env_is_real(expert.env) ? "real" : "simulated") +
                  " one (/data env kind); compare a policy with demonstrations of the same cell");
    const auto diff = env_differences(expert.env, e.env);
    if (!diff.empty()) {
      std::string keys;
      for (size_t i = 0; i < diff.size() && i < 6; ++i) keys += (i ? ", " : "") + diff[i];
      if (diff.size() > 6) keys += ", ... (" + std::to_string(diff.size()) + " in all)";
      throw Error(path + ": cell configuration (/data env) differs from the expert dataset " + expert_path +
                  " at " + keys + "; evaluate the policy in the expert's cell");
    }
    PolicyResult& r = e.row;
    r.paper = paper_numbers(r.strategy);
    const auto g = std::find_if(groups.begin(), groups.end(), [&](const std::vector<PolicyResult>& x) {
      return x.front().name == r.name && x.front().condition == r.condition;
    });
    if (g == groups.end()) groups.emplace_back(1, std::move(r));
    else g->push_back(std::move(r));
  }
  for (auto& g : groups) {
    StrategyRow row = make_row(std::move(g), report.expert);
    (row.condition.empty() ? report.policies : report.conditions).push_back(std::move(row));
  }
  std::stable_sort(report.policies.begin(), report.policies.end(), [](const StrategyRow& a, const StrategyRow& b) {
    if (a.w1_n.has_value() != b.w1_n.has_value()) return a.w1_n.has_value();
    return a.w1_n && *a.w1_n < *b.w1_n;
  });
  report.paired = rows_paired(report.policies);
  bootstrap_rows(report.policies, report.expert, options, report.paired, &report.prob_lower);
  bootstrap_rows(report.conditions, report.expert, options, rows_paired(report.conditions), nullptr);
  return report;
}

std::string report_markdown(const Report& report) {
  std::ostringstream md;
  const PolicyResult& ex = report.expert;
  const bool multi = report.seeds_max() > 1;
  md << "# Peak-force report\n\n";
  if (!report.provenance.empty()) {
    for (const auto& [key, value] : report.provenance) md << "- " << key << ": " << value << "\n";
    md << "\n";
  }
  md << "Expert: `" << ex.file << "`: " << ex.success.trials << " demonstrations, " << ex.success.successes
     << " successful; median peak Fz " << fixed(ex.forces->median, 2) << " N (quartiles " << fixed(ex.forces->q1, 2)
     << "-" << fixed(ex.forces->q3, 2) << " N).\n\n";
  md << "Policies ranked by the 1-Wasserstein distance W between their peak-Fz sample (successful "
        "rollouts" << (multi ? " of all training seeds pooled" : "") << ") and the expert's (successful "
        "demonstrations); lower is closer to the expert's gentle press. The paper's numbers (Section V) are beside "
        "ours.";
  if (multi) {
    // Whether seeds heard their own detector (pipeline --detector-draws): the intervals then include its draw.
    std::string own;
    int64_t draws = 0;
    for (const StrategyRow& r : report.policies)
      if (r.asts > 1) {
        own += (own.empty() ? "" : ", ") + r.name;
        draws = std::max(draws, r.asts);
      }
    if (own.empty())
      md << " Every seed of a policy was trained on the same demonstrations and (for the audio strategies) the same "
            "AST, so the intervals are conditional on that one draw of data and detector.";
    else
      md << " Every seed of a policy was trained on the same demonstrations. The seeds of " << own
         << " heard their own click detector (" << draws
         << " ASTs, a fine-tuning draw per seed), so their per-seed spread includes the detector's draw; the pooled success "
            "intervals count rollouts and do not widen with it (W's bootstrap resamples the seeds). The other policies' seeds share one AST, and their "
            "intervals are conditional on it.";
  }
  md << "\n\n";
  md << "| rank | policy | strategy | seeds | rollouts | SR per seed | SR pooled [95 % CI] | SR mean +- sd over seeds | "
        "pressed | stops | timeouts | median peak Fz [N] | W per seed [N] | W pooled [95 % CI] [N] | "
        "paper median [N] | paper W [N] | paper SR |\n";
  md << "|---:|---|---|---:|---:|---|---|---|---:|---:|---:|---:|---|---|---:|---:|---|\n";
  auto outcome_cols = [](int64_t pressed, int64_t stops, int64_t timeouts) {
    return " | " + std::to_string(pressed) + " | " + std::to_string(stops) + " | " + std::to_string(timeouts);
  };
  md << "| - | expert | demonstrations | - | " << ex.success.trials << " | - | " << format_success_rate(ex.success)
     << " | -" << outcome_cols(ex.pressed, ex.protective_stops, ex.timeouts) << " | " << fixed(ex.forces->median, 2)
     << " | - | - " << paper_cols(ex.paper) << "\n";
  int rank = 1;
  for (const StrategyRow& r : report.policies) {
    md << "| " << (r.w1_n ? std::to_string(rank++) : std::string("-")) << " | " << r.name << " | "
       << (r.strategy.empty() ? "-" : r.strategy) << " | " << r.seeds.size() << " | " << r.success.trials << " | "
       << per_seed(r, false) << " | " << format_success_rate(r.success) << " | "
       << spread_text(r.seed_success, 100, 0, " %") << outcome_cols(r.pressed, r.protective_stops, r.timeouts)
       << " | " << (r.forces ? fixed(r.forces->median, 2) : std::string("-")) << " | " << per_seed(r, true) << " | "
       << w_interval(r) << " " << paper_cols(r.paper) << "\n";
  }
  md << "\n";
  // The ranking with the probability of each step, then the whole matrix.
  std::vector<size_t> ranked;
  for (size_t i = 0; i < report.policies.size(); ++i)
    if (report.policies[i].w1_n) ranked.push_back(i);
  if (ranked.size() > 1) {
    md << "Ranking by pooled W (closest to the expert first), with the bootstrap probability that each is closer "
          "than the next: ";
    for (size_t k = 0; k < ranked.size(); ++k) {
      md << "**" << report.policies[ranked[k]].name << "**";
      if (k + 1 < ranked.size())
        md << " (P(W lower than the next) = " << fixed(report.prob_lower[ranked[k]][ranked[k + 1]], 2) << ") > ";
    }
    md << ".\n\n";
    md << "P(W of row < W of column), " << report.bootstrap_replicates << " bootstrap replicates"
       << (report.paired ? " resampling start poses jointly across policies (paired design)" : " (unpaired)") << ":\n\n";
    md << "| |";
    for (const StrategyRow& r : report.policies) md << " " << r.name << " |";
    md << "\n|---|";
    for (size_t i = 0; i < report.policies.size(); ++i) md << "---:|";
    md << "\n";
    for (size_t a = 0; a < report.policies.size(); ++a) {
      md << "| " << report.policies[a].name << " |";
      for (size_t b = 0; b < report.policies.size(); ++b)
        md << " " << (a == b ? std::string("-") : fixed(report.prob_lower[a][b], 2)) << " |";
      md << "\n";
    }
    md << "\n";
  }
  if (!report.conditions.empty()) {
    md << "## Other conditions\n\n![success and W against the audio latency](sweep.svg)\n\n";
    md << "The same policies evaluated under other conditions (an audio latency sweep; a weaker click detector), on "
          "the same start poses. The main condition's row of each strategy is repeated for reference.\n\n";
    md << "| policy | condition | audio latency | seeds | SR per seed | SR pooled [95 % CI] | median peak Fz [N] | "
          "W pooled [95 % CI] [N] |\n";
    md << "|---|---|---|---:|---|---|---:|---|\n";
    auto condition_row = [&](const StrategyRow& r) {
      md << "| " << r.name << " | " << (r.condition.empty() ? "main" : r.condition) << " | " << latency_text(r)
         << " | " << r.seeds.size() << " | " << per_seed(r, false) << " | " << format_success_rate(r.success) << " | "
         << (r.forces ? fixed(r.forces->median, 2) : std::string("-")) << " | " << w_interval(r) << " |\n";
    };
    std::vector<std::string> shown;
    for (const StrategyRow& c : report.conditions) {
      if (std::find(shown.begin(), shown.end(), c.strategy) == shown.end()) {
        shown.push_back(c.strategy);
        for (const StrategyRow& p : report.policies)
          if (p.strategy == c.strategy) condition_row(p);
      }
      condition_row(c);
    }
    md << "\n";
  }
  md << "SR: successes / rollouts with the equal-tailed 95 % credible interval of the Beta(s+1, n-s+1) "
        "posterior (uniform prior), pooled over the seeds; the mean +- sample standard deviation is over the "
        "seeds' own rates. Pressed: episodes in which the instrumented button reported a press; "
        "stops: protective stops (|F| above the cell's limit); timeouts: the time limit passed without a press "
        "followed by a retraction. Medians and quartiles: linear interpolation between order statistics "
        "(numpy's default). W: exact 1-Wasserstein distance between the empirical distributions, in N. W's "
        "interval: percentile bootstrap ("
     << report.bootstrap_replicates << " replicates, seed " << report.bootstrap_seed
     << ") resampling the expert's demonstrations, the training seeds and "
     << (report.paired ? "the start poses (shared by every seed and policy: a two-way, \"pigeonhole\" bootstrap)"
                       : "the rollouts within each seed")
     << "; a replicate without any successful rollout has no W (counted in report.json, "
        "w1_undefined_replicates) and, in a comparison, loses. Known weakness: W of finite samples is biased "
        "upwards and the plain bootstrap is not consistent where the true W is 0 (Sommerfeld & Munk 2016), so "
        "intervals near 0 say \"as close as these samples can tell\", not an exact bound.\n\n";
  bool detector_lines = false;
  for (const StrategyRow& r : report.policies) {
    const std::string detector = data::format_detector_score(r.input, r.success.trials);
    if (detector.empty()) continue;
    md << "- " << r.name << ": the click detector it received in place of the button state was " << detector
       << (r.seeds.size() > 1 ? " (all seeds)" : "") << " (obs/policy_input against the instrumented press).\n";
    detector_lines = true;
  }
  if (detector_lines) md << "\n";
  md << "![peak force distributions](forces.svg)\n";
  return md.str();
}

std::string report_json(const Report& report) {
  json j;
  j["format"] = "ipress.wasserstein_report";
  j["version"] = 2;
  j["definitions"] = {
      {"success_ci95", "equal-tailed 95 % credible interval, posterior Beta(s+1, n-s+1) (Beta(1,1) prior), pooled over "
                       "a policy's seeds"},
      {"peak_fz_n", "peak vertical force of the successful episodes [N]; quantiles by linear interpolation"},
      {"w1_n", "1-Wasserstein distance to the expert's peak-force sample [N], all seeds pooled; null when undefined"},
      {"w1_ci95", "percentile bootstrap interval of w1_n (eval/study.h): resamples the expert's demonstrations, the "
                  "training seeds and the start poses (paired) or the rollouts within each seed (unpaired); biased "
                  "and not consistent near W = 0 (Sommerfeld & Munk 2016)"},
      {"p_a_lower", "bootstrap probability that a's pooled W1 is lower than b's (ties 1/2; undefined W1 is larger)"},
      {"ast_hash", "content hash of the AST the evaluated policy heard (from the evaluation's run_identity); null "
                   "for a policy without one"},
      {"asts", "distinct ASTs among a policy's seeds: 1 when they share a detector, > 1 when each seed heard its "
               "own (pipeline --detector-draws)"}};
  json prov = json::object();
  for (const auto& [k, v] : report.provenance) prov[k] = v;
  j["provenance"] = prov;
  j["bootstrap"] = {{"replicates", report.bootstrap_replicates},
                    {"seed", report.bootstrap_seed},
                    {"paired", report.paired},
                    {"method", report.paired ? "two-way (seeds x start poses) percentile bootstrap"
                                             : "seeds, then rollouts within seeds; percentile"}};
  j["expert"] = row_json(report.expert);
  j["policies"] = json::array();
  int rank = 1;
  for (const StrategyRow& r : report.policies) {
    json row = strategy_json(r);
    row["rank"] = r.w1_n ? json(rank++) : json(nullptr);
    j["policies"].push_back(std::move(row));
  }
  j["pairwise"] = json::array();
  for (size_t a = 0; a < report.policies.size(); ++a)
    for (size_t b = 0; b < report.policies.size(); ++b)
      if (a != b)
        j["pairwise"].push_back(
            {{"a", report.policies[a].name}, {"b", report.policies[b].name}, {"p_a_lower", report.prob_lower[a][b]}});
  j["conditions"] = json::array();
  for (const StrategyRow& r : report.conditions) j["conditions"].push_back(strategy_json(r));
  return j.dump(2) + "\n";
}

std::string forces_csv(const Report& report) {
  std::string csv = "policy,condition,training_seed,episode,peak_fz_n\n";
  auto rows = [&csv](const PolicyResult& r) {
    for (size_t i = 0; i < r.peak_fz_n.size(); ++i) {
      char buf[40];
      std::snprintf(buf, sizeof buf, "%.17g", r.peak_fz_n[i]);
      csv += csv_field(r.name) + "," + csv_field(r.condition) + "," + csv_field(r.training_seed) + "," +
             csv_field(r.episodes[i]) + "," + buf + "\n";
    }
  };
  rows(report.expert);
  for (const StrategyRow& r : report.policies)
    for (const PolicyResult& s : r.seeds) rows(s);
  for (const StrategyRow& r : report.conditions)
    for (const PolicyResult& s : r.seeds) rows(s);
  return csv;
}

std::string report_summary(const Report& report) {
  std::string out = figure_label(report.expert, true) + "  median " + fixed(report.expert.forces->median, 2) + " N\n";
  for (const StrategyRow& r : report.policies) {
    out += figure_label(r);
    out += r.forces ? "  median " + fixed(r.forces->median, 2) + " N\n" : std::string("  (no successful rollouts)\n");
  }
  for (const StrategyRow& r : report.conditions) {
    out += figure_label(r);
    out += r.forces ? "  median " + fixed(r.forces->median, 2) + " N\n" : std::string("  (no successful rollouts)\n");
  }
  return out;
}

void write_report(const Report& report, const std::string& out_dir) {
  const fs::path dir(out_dir);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir)) throw Error(out_dir + ": cannot create the output directory");
  std::vector<ForceSeries> series;
  ForceSeries expert_series;
  expert_series.label = figure_label(report.expert, true);
  expert_series.values = report.expert.peak_fz_n;
  expert_series.empty_note = "no successful demonstrations";
  series.push_back(std::move(expert_series));
  const int64_t seeds = report.seeds_max();
  std::vector<std::string> names;
  for (int64_t k = 0; k < seeds && seeds > 1; ++k) names.push_back("seed " + std::to_string(k + 1));
  for (const StrategyRow& r : report.policies) {
    ForceSeries s;
    s.label = figure_label(r);
    s.values = r.peak_fz_n;
    if (seeds > 1) {
      s.groups = r.peak_seed;
      s.group_names = names;
    }
    series.push_back(std::move(s));
  }
  const std::string svg = force_plot_svg(series);
  std::vector<std::pair<fs::path, std::string>> files = {{dir / "report.json", report_json(report)},
                                                         {dir / "forces.csv", forces_csv(report)},
                                                         {dir / "forces.svg", svg},
                                                         {dir / "report.md", report_markdown(report)}};
  const std::vector<SweepSeries> sweep = sweep_series(report);
  if (!sweep.empty())
    files.emplace_back(dir / "sweep.svg",
                       sweep_plot_svg(sweep, "Audio latency and a weaker click detector (" +
                                                 std::to_string(report.seeds_max()) + " training seeds each)"));
  write_all_atomically(files);
}

}  // namespace ipress::eval
