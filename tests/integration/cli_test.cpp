// The ipress tool's top level: version, help, and honest refusal of commands not built yet.
#include <gtest/gtest.h>

#include "ipress/core/version.h"
#include "support/run_command.h"

using ipress::testing::ipress_binary;
using ipress::testing::run_command;

TEST(Cli, VersionPrintsLibraryVersion) {
  const auto r = run_command(ipress_binary() + " --version");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("ipress " + ipress::version_string()), std::string::npos) << r.output;
}

TEST(Cli, HelpListsThePipelineSubcommands) {
  const auto r = run_command(ipress_binary() + " --help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* sub : {"collect", "pretrain-ast", "finetune-ast", "train-policy", "evaluate",
                          "wasserstein-report", "pipeline"}) {
    EXPECT_NE(r.output.find(sub), std::string::npos) << "missing subcommand " << sub;
  }
}

TEST(Cli, NoSubcommandIsAnError) {
  const auto r = run_command(ipress_binary());
  EXPECT_NE(r.exit_code, 0);
}

TEST(Cli, UnknownSubcommandIsAnError) {
  const auto r = run_command(ipress_binary() + " frobnicate");
  EXPECT_NE(r.exit_code, 0);
}
