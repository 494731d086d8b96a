// ipress: one binary, one file per subcommand under apps/.
#include <algorithm>
#include <cstdio>
#include <iterator>
#include <cstdlib>
#include <exception>
#include <string>
#include <vector>

#include "commands.h"
#include "ipress/base/dist.h"
#include "ipress/base/error.h"
#include "ipress/base/interrupt.h"
#include "ipress/base/version.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"
#include "runtime_env.h"

namespace {

// The options before the subcommand: each sets a process-wide kernel setting and exports it to the
// environment (pipeline's child processes read it). values: the accepted ones, the default first.
struct ProcessOption {
  const char* flag;
  const char* env;
  std::vector<std::string> values;
  void (*apply)(const std::string& value);
  const char* help;
};

const ProcessOption kProcessOptions[] = {
    {"--matmul-precision", "IPRESS_MATMUL_PRECISION", {"highest", "medium"},
     [](const std::string& v) { ipress::kernels::set_matmul_precision(ipress::kernels::parse_matmul_precision(v)); },
     "matrix products: highest (float32) or medium (bfloat16 inputs, float32 sums; ~2x the "
     "multiply rate on AVX512_BF16 CPUs, ~3 significant digits per product), as "
     "torch.set_float32_matmul_precision"},
    {"--conv-algorithm", "IPRESS_CONV_ALGORITHM", {"winograd-4x4", "winograd-2x2", "winograd", "gemm"},
     [](const std::string& v) { ipress::kernels::set_conv_algorithm(ipress::kernels::parse_conv_algorithm(v)); },
     "stride-1 3x3 convolutions: winograd-4x4 (Winograd F(4x4, 3x3) where the shape and batch suit "
     "it, 4x fewer multiplications, F(2x2, 3x3) where they suit only that), winograd-2x2 (F(2x2, "
     "3x3) alone, 2.25x fewer; 'winograd' is its older name) or gemm (the direct products, the "
     "numerics of ipress before Winograd); the Winograd forms sum in float32 in another order"},
};

}  // namespace

int main(int argc, char** argv) {
  ipress::apps::ensure_passive_omp_wait(argv);
  // Under mpirun (and built with MPI) this process is one rank of a job (base/dist.h); else one process.
  ipress::dist::init(&argc, &argv);
  // Ctrl-C / SIGTERM: the running stage stops at its next safe point, saving what it can.
  ipress::install_stop_handlers();
  CLI::App app{"ipress: instrumented learning of gentle button presses (simulated UR3e cell, "
               "fingertip audio, Diffusion Policy)"};
  app.set_version_flag("--version", "ipress " + ipress::version_string() + " (commit " + ipress::build_commit() + ")");
  app.require_subcommand(1);
  // Process-wide, set before the subcommand runs; exported for pipeline's child processes.
  for (const ProcessOption& po : kProcessOptions)
    app.add_option_function<std::string>(
           po.flag,
           [&po](const std::string& v) {
             po.apply(v);
             setenv(po.env, v.c_str(), 1);
           },
           po.help)
        ->envname(po.env)
        ->check(CLI::IsMember(po.values))
        ->default_str(po.values.front());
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
  ipress::apps::add_cell_commands(app);
  // A first word that names no subcommand: say so (CLI11 would say only "A subcommand is required").
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (std::any_of(std::begin(kProcessOptions), std::end(kProcessOptions),
                    [&](const ProcessOption& po) { return a == po.flag; })) {
      ++i;
      continue;
    }
    if (!a.empty() && a[0] == '-') continue;
    bool known_name = true;
    try {
      (void)app.get_subcommand(a);
    } catch (const CLI::OptionNotFound&) {
      known_name = false;
    }
    if (!known_name) {
      std::string known;
      for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; }))
        known += (known.empty() ? "" : ", ") + sub->get_name();
      std::fprintf(stderr, "ipress: unknown subcommand '%s' (known: %s; ipress --help)\n", a.c_str(), known.c_str());
      return 2;
    }
    // Under mpirun only the stages that split their work over ranks run; the others would do the
    // same work N times and race for one output.
    static const char* const kSplit[] = {"collect", "evaluate", "features", "pretrain-ast", "finetune-ast", "train-policy"};
    if (ipress::dist::active() && std::find(std::begin(kSplit), std::end(kSplit), a) == std::end(kSplit)) {
      std::string split;
      for (const char* name : kSplit) split += std::string(split.empty() ? "" : ", ") + name;
      if (ipress::dist::is_root())
        std::fprintf(stderr, "ipress: %s does not split its work over MPI ranks; run it as one process (the ones that "
                             "do: %s)\n", a.c_str(), split.c_str());
      ipress::dist::finalize();
      return 2;
    }
    break;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // every rank parses the same command line: each exits with the same code, no rank waits
    if (ipress::dist::active()) {
      if (ipress::dist::is_root()) app.exit(e);
      ipress::dist::finalize();
      return e.get_exit_code() == 0 ? 0 : 2;
    }
    // CLI11 prints the message (or the help / version, which exit 0); a malformed command line is
    // exit code 2, as for most Unix tools, not CLI11's own codes (105, 106, ...).
    return app.exit(e) == 0 ? 0 : 2;
  } catch (const ipress::Interrupted& e) {
    std::fprintf(stderr, "ipress: %s\n", e.what());
    // The other ranks may wait in a collective for this one: the whole job ends.
    if (ipress::dist::active()) ipress::dist::abort_job(128 + (ipress::stop_signal() > 0 ? ipress::stop_signal() : 2));
    return 128 + (ipress::stop_signal() > 0 ? ipress::stop_signal() : 2);
  } catch (const ipress::Error& e) {
    if (ipress::dist::active()) {
      ipress::dist::error_message(e.what());
      ipress::dist::abort_job(1);
    }
    std::fprintf(stderr, "ipress: error: %s\n", e.what());
    // Not through exit(): after a failed write (a full disk) libhdf5 1.10.8 keeps the dataset
    // whose close failed and crashes closing it again in its atexit handler. Everything of ours
    // is closed or removed by now; stdout and stderr are flushed.
    std::fflush(stdout);
    std::fflush(stderr);
    std::_Exit(1);
  } catch (const std::exception& e) {
    if (ipress::dist::active()) {
      ipress::dist::error_message(std::string("unexpected: ") + e.what());
      ipress::dist::abort_job(1);
    }
    std::fprintf(stderr, "ipress: unexpected error: %s\n", e.what());
    return 1;
  }
  ipress::dist::finalize();
  return 0;
}
