#pragma once
// Each subcommand lives in its own file apps/<name>.cpp and registers itself here.
// A subcommand parses flags and calls one library function (thin tools, thick library).
#include <CLI/CLI.hpp>

namespace ipress::apps {

/// Commands that are not built yet: they are listed in --help and exit non-zero when run.
void add_not_built_commands(CLI::App& app);
/// apps/collect.cpp, apps/inspect.cpp, apps/export.cpp
void add_collect_command(CLI::App& app);
void add_inspect_command(CLI::App& app);
void add_export_command(CLI::App& app);
/// apps/wasserstein_report.cpp
void add_wasserstein_report_command(CLI::App& app);
/// apps/evaluate.cpp
void add_evaluate_command(CLI::App& app);
/// apps/spectrogram.cpp
void add_spectrogram_command(CLI::App& app);
/// apps/pretrain_ast.cpp, apps/finetune_ast.cpp, apps/features.cpp
void add_pretrain_ast_command(CLI::App& app);
void add_finetune_ast_command(CLI::App& app);
void add_features_command(CLI::App& app);

/// apps/train_policy.cpp
void add_train_policy_command(CLI::App& app);
/// apps/pipeline.cpp
void add_pipeline_command(CLI::App& app);
/// apps/cell_tools.cpp: cell-check, cell-teach
void add_cell_commands(CLI::App& app);

}  // namespace ipress::apps
