#include "ipress/eval/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <system_error>

#include "ipress/core/error.h"
#include "ipress/data/dataset.h"
#include "ipress/data/hdf5.h"
#include "ipress/eval/force_plot.h"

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
  if (expected == data::EpisodeKind::Rollouts) r.input = data::score_policy_input(reader);
  return out;
}

// Differences between the cell configurations of two env JSON texts, as JSON-pointer paths
// ("/cell/button/actuation_force_n"). The env holds the cell under "cell" and the expert's
// parameters under "expert" (SCHEMA.md); only the cell must match, since rollouts come from a
// policy, not the expert. An env without "cell" is compared whole.
std::vector<std::string> env_differences(const std::string& a, const std::string& b) {
  json ja, jb;
  try {
    ja = json::parse(a);
    jb = json::parse(b);
  } catch (const json::exception&) {
    return a == b ? std::vector<std::string>{} : std::vector<std::string>{"(env is not JSON; texts differ)"};
  }
  std::string prefix;
  if (ja.is_object() && jb.is_object() && ja.contains("cell") && jb.contains("cell")) {
    ja = ja["cell"];
    jb = jb["cell"];
    prefix = "/cell";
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

std::string figure_label(const PolicyResult& r, bool is_expert) {
  std::string label = r.name + "  SR " + format_success_rate(r.success);
  if (is_expert) return label;
  return label + (r.w1_n ? "  W=" + fixed(*r.w1_n, 1) + " N" : "  W undefined");
}

json summary_json(const std::optional<SampleSummary>& s) {
  if (!s) return nullptr;
  return {{"n", s->n}, {"min", s->min}, {"q1", s->q1}, {"median", s->median},
          {"q3", s->q3}, {"max", s->max}, {"mean", s->mean}};
}

json row_json(const PolicyResult& r) {
  json j;
  j["name"] = r.name;
  j["strategy"] = r.strategy;
  j["file"] = r.file;
  j["episodes"] = r.success.trials;
  j["successes"] = r.success.successes;
  j["success_rate"] = r.success.rate;
  j["success_ci95"] = {r.success.lower, r.success.upper};
  j["success_posterior_mean"] = r.success.posterior_mean;
  j["pressed"] = r.pressed;
  j["protective_stops"] = r.protective_stops;
  j["timeouts"] = r.timeouts;
  j["peak_fz_n"] = summary_json(r.forces);
  if (r.input.scores_detector())
    j["click_detector"] = {{"early_positive", r.input.early_positive}, {"detected", r.input.detected},
                           {"missed", r.input.missed}, {"latency_median_steps", r.input.latency_median_steps}};
  else
    j["click_detector"] = nullptr;
  if (r.paper) {
    j["paper"] = {{"median_peak_fz_n", r.paper->median_peak_fz_n},
                  {"w1_n", r.paper->w1_n ? json(*r.paper->w1_n) : json(nullptr)},
                  {"success_rate", r.paper->success_rate.empty() ? json(nullptr) : json(r.paper->success_rate)}};
  } else {
    j["paper"] = nullptr;
  }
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

}  // namespace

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

Report build_report(const std::string& expert_path, const std::vector<std::string>& eval_paths) {
  if (eval_paths.empty()) throw Error("wasserstein-report: no evaluation files given");
  FileContents expert = read_file(expert_path, data::EpisodeKind::Demos);
  Report report;
  report.expert = std::move(expert.row);
  report.expert.name = "expert";
  report.expert.strategy = "expert";
  report.expert.paper = paper_numbers("expert");
  if (report.expert.peak_fz_n.empty())
    throw Error(expert_path + ": no successful demonstration, so the expert's force distribution is empty");

  for (const std::string& path : eval_paths) {
    FileContents e = read_file(path, data::EpisodeKind::Rollouts);
    const auto diff = env_differences(expert.env, e.env);
    if (!diff.empty()) {
      std::string keys;
      for (size_t i = 0; i < diff.size() && i < 6; ++i) keys += (i ? ", " : "") + diff[i];
      if (diff.size() > 6) keys += ", ... (" + std::to_string(diff.size()) + " in all)";
      throw Error(path + ": cell configuration (/data env) differs from the expert dataset " + expert_path +
                  " at " + keys + "; evaluate the policy in the expert's cell");
    }
    PolicyResult& r = e.row;
    if (!r.peak_fz_n.empty()) r.w1_n = wasserstein_1d(r.peak_fz_n, report.expert.peak_fz_n);
    r.paper = paper_numbers(r.strategy);
    report.policies.push_back(std::move(r));
  }
  std::stable_sort(report.policies.begin(), report.policies.end(), [](const PolicyResult& a, const PolicyResult& b) {
    if (a.w1_n.has_value() != b.w1_n.has_value()) return a.w1_n.has_value();
    return a.w1_n && *a.w1_n < *b.w1_n;
  });
  return report;
}

std::string report_markdown(const Report& report) {
  std::ostringstream md;
  const PolicyResult& ex = report.expert;
  md << "# Peak-force report\n\n";
  md << "Expert: `" << ex.file << "`: " << ex.success.trials << " demonstrations, " << ex.success.successes
     << " successful; median peak Fz " << fixed(ex.forces->median, 2) << " N (quartiles " << fixed(ex.forces->q1, 2)
     << "-" << fixed(ex.forces->q3, 2) << " N).\n\n";
  md << "Policies ranked by the 1-Wasserstein distance W between their peak-Fz sample (successful "
        "rollouts) and the expert's (successful demonstrations); lower is closer to the expert's gentle "
        "press. The paper's numbers (Section V) are beside ours.\n\n";
  md << "| rank | policy | strategy | rollouts | SR [95 % CI] | pressed | stops | timeouts | median peak Fz [N] | W [N] | "
        "paper median [N] | paper W [N] | paper SR |\n";
  md << "|---:|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---|\n";
  auto outcome_cols = [](const PolicyResult& r) {
    return " | " + std::to_string(r.pressed) + " | " + std::to_string(r.protective_stops) + " | " +
           std::to_string(r.timeouts);
  };
  auto paper_cols = [](const PolicyResult& r) {
    if (!r.paper) return std::string("| - | - | - |");
    return "| " + fixed(r.paper->median_peak_fz_n, 2) + " | " + (r.paper->w1_n ? fixed(*r.paper->w1_n, 1) : "-") + " | " +
           (r.paper->success_rate.empty() ? "-" : r.paper->success_rate) + " |";
  };
  md << "| - | expert | demonstrations | " << ex.success.trials << " | " << format_success_rate(ex.success)
     << outcome_cols(ex) << " | " << fixed(ex.forces->median, 2) << " | - " << paper_cols(ex) << "\n";
  int rank = 1;
  for (const PolicyResult& r : report.policies) {
    md << "| " << (r.w1_n ? std::to_string(rank++) : std::string("-")) << " | " << r.name << " | "
       << (r.strategy.empty() ? "-" : r.strategy) << " | " << r.success.trials << " | " << format_success_rate(r.success)
       << outcome_cols(r) << " | " << (r.forces ? fixed(r.forces->median, 2) : std::string("-")) << " | "
       << (r.w1_n ? fixed(*r.w1_n, 2) : std::string(kUndefinedW)) << " " << paper_cols(r) << "\n";
  }
  md << "\nSR: successes / rollouts with the equal-tailed 95 % credible interval of the Beta(s+1, n-s+1) "
        "posterior (uniform prior). Pressed: episodes in which the instrumented button reported a press; "
        "stops: protective stops (|F| above the cell's limit); timeouts: the time limit passed without a press "
        "followed by a retraction. Medians and quartiles: linear interpolation between order statistics "
        "(numpy's default). W: exact 1-Wasserstein distance between the empirical distributions, in N.\n\n";
  bool detector_lines = false;
  for (const PolicyResult& r : report.policies) {
    const std::string detector = data::format_detector_score(r.input, r.success.trials);
    if (detector.empty()) continue;
    md << "- " << r.name << ": the click detector it received in place of the button state was " << detector
       << " (obs/policy_input against the instrumented press).\n";
    detector_lines = true;
  }
  if (detector_lines) md << "\n";
  md << "![peak force distributions](forces.svg)\n";
  return md.str();
}

std::string report_json(const Report& report) {
  json j;
  j["format"] = "ipress.wasserstein_report";
  j["version"] = 1;
  j["definitions"] = {
      {"success_ci95", "equal-tailed 95 % credible interval, posterior Beta(s+1, n-s+1) (Beta(1,1) prior)"},
      {"peak_fz_n", "peak vertical force of the successful episodes [N]; quantiles by linear interpolation"},
      {"w1_n", "1-Wasserstein distance to the expert's peak-force sample [N]; null when undefined"}};
  j["expert"] = row_json(report.expert);
  j["policies"] = json::array();
  int rank = 1;
  for (const PolicyResult& r : report.policies) {
    json row = row_json(r);
    row["rank"] = r.w1_n ? json(rank++) : json(nullptr);
    row["w1_n"] = r.w1_n ? json(*r.w1_n) : json(nullptr);
    if (!r.w1_n) row["w1_note"] = kUndefinedW;
    j["policies"].push_back(std::move(row));
  }
  return j.dump(2) + "\n";
}

std::string forces_csv(const Report& report) {
  std::string csv = "policy,episode,peak_fz_n\n";
  auto rows = [&csv](const PolicyResult& r) {
    for (size_t i = 0; i < r.peak_fz_n.size(); ++i) {
      char buf[40];
      std::snprintf(buf, sizeof buf, "%.17g", r.peak_fz_n[i]);
      csv += csv_field(r.name) + "," + csv_field(r.episodes[i]) + "," + buf + "\n";
    }
  };
  rows(report.expert);
  for (const PolicyResult& r : report.policies) rows(r);
  return csv;
}

std::string report_summary(const Report& report) {
  std::string out = figure_label(report.expert, true) + "  median " + fixed(report.expert.forces->median, 2) + " N\n";
  for (const PolicyResult& r : report.policies) {
    out += figure_label(r, false);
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
  series.push_back({figure_label(report.expert, true), report.expert.peak_fz_n, "no successful demonstrations"});
  for (const PolicyResult& r : report.policies) series.push_back({figure_label(r, false), r.peak_fz_n});
  const std::string svg = force_plot_svg(series);
  write_all_atomically({{dir / "report.json", report_json(report)},
                        {dir / "forces.csv", forces_csv(report)},
                        {dir / "forces.svg", svg},
                        {dir / "report.md", report_markdown(report)}});
}

}  // namespace ipress::eval
