// The ipress tool's top level: version, help, honest refusal of commands not built yet, and the
// process-wide --matmul-precision and --conv-algorithm options.
#include <gtest/gtest.h>

#include <filesystem>

#include "ipress/base/version.h"
#include "ipress/io/safetensors.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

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

// --matmul-precision (or IPRESS_MATMUL_PRECISION) sets kernels::MatmulPrecision for the whole
// process; checkpoints record it; a bad value is refused before any work.
TEST(Cli, MatmulPrecisionIsRecordedAndValidated) {
  ipress::testing::TempDir dir;
  const std::string common = " pretrain-ast --preset ast-tiny --steps 1 --batch 2 --valid-per-class 1 --threads 2 --out ";
  auto r = run_command(ipress_binary() + " --matmul-precision bf16" + common + dir.file("bad.safetensors"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--matmul-precision"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir.file("bad.safetensors")));
  struct Case {
    std::string prefix, suffix, expected;
  };
  const Case cases[] = {{"", "", "highest"},
                        {"", " --matmul-precision medium", "medium"},
                        {"IPRESS_MATMUL_PRECISION=medium ", "", "medium"}};
  int i = 0;
  for (const Case& c : cases) {
    const std::string out = dir.file("ast" + std::to_string(i++) + ".safetensors");
    r = run_command(c.prefix + ipress_binary() + c.suffix + common + out);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(ipress::io::read_safetensors(out).metadata.at("ipress.matmul_precision"), c.expected)
        << c.prefix << c.suffix;
  }
}

// --conv-algorithm (or IPRESS_CONV_ALGORITHM) likewise: kernels::ConvAlgorithm for the process,
// recorded in checkpoints, a bad value refused before any work.
TEST(Cli, ConvAlgorithmIsRecordedAndValidated) {
  ipress::testing::TempDir dir;
  const std::string common = " pretrain-ast --preset ast-tiny --steps 1 --batch 2 --valid-per-class 1 --threads 2 --out ";
  auto r = run_command(ipress_binary() + " --conv-algorithm fft" + common + dir.file("bad.safetensors"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("--conv-algorithm"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir.file("bad.safetensors")));
  struct Case {
    std::string prefix, suffix, expected;
  };
  const Case cases[] = {{"", "", "winograd"},
                        {"", " --conv-algorithm gemm", "gemm"},
                        {"IPRESS_CONV_ALGORITHM=gemm ", "", "gemm"}};
  int i = 0;
  for (const Case& c : cases) {
    const std::string out = dir.file("conv" + std::to_string(i++) + ".safetensors");
    r = run_command(c.prefix + ipress_binary() + c.suffix + common + out);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(ipress::io::read_safetensors(out).metadata.at("ipress.conv_algorithm"), c.expected)
        << c.prefix << c.suffix;
  }
}
