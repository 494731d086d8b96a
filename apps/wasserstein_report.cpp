// ipress wasserstein-report: rank evaluated policies by the W1 distance of their peak-force
// sample to the expert's; writes report.md, report.json, forces.csv, forces.svg.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "commands.h"
#include "ipress/eval/report.h"

namespace ipress::apps {

void add_wasserstein_report_command(CLI::App& app) {
  struct Args {
    std::string expert, out;
    std::vector<std::string> evals;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand("wasserstein-report", "rank policies by W1 distance of peak force to the expert");
  sub->add_option("--expert", args->expert, "expert demonstrations (demos.h5)")->required();
  sub->add_option("--eval", args->evals, "evaluation files (eval_S.h5 ...)")->required();
  sub->add_option("--out", args->out, "output directory (created if needed)")->required();
  sub->callback([args]() {
    const eval::Report report = eval::build_report(args->expert, args->evals);
    eval::write_report(report, args->out);
    std::printf("%s", eval::report_summary(report).c_str());
    std::printf("wrote %s/{report.md,report.json,forces.csv,forces.svg}\n", args->out.c_str());
  });
}

}  // namespace ipress::apps
