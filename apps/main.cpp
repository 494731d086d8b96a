// ipress: one binary, one file per subcommand under apps/.
#include <cstdio>
#include <exception>

#include "commands.h"
#include "ipress/core/error.h"
#include "ipress/core/version.h"
#include "runtime_env.h"

int main(int argc, char** argv) {
  ipress::apps::ensure_passive_omp_wait(argv);
  CLI::App app{"ipress: instrumented learning of gentle button presses (simulated UR3e cell, "
               "fingertip audio, Diffusion Policy)"};
  app.set_version_flag("--version", "ipress " + ipress::version_string());
  app.require_subcommand(1);
  ipress::apps::add_not_built_commands(app);
  ipress::apps::add_collect_command(app);
  ipress::apps::add_inspect_command(app);
  ipress::apps::add_export_command(app);
  ipress::apps::add_wasserstein_report_command(app);
  ipress::apps::add_spectrogram_command(app);
  ipress::apps::add_evaluate_command(app);
  ipress::apps::add_pretrain_ast_command(app);
  ipress::apps::add_finetune_ast_command(app);
  ipress::apps::add_features_command(app);
  ipress::apps::add_train_policy_command(app);
  ipress::apps::add_pipeline_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const ipress::Error& e) {
    std::fprintf(stderr, "ipress: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ipress: unexpected error: %s\n", e.what());
    return 1;
  }
  return 0;
}
