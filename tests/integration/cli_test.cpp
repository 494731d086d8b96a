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

// A process-wide option before the subcommand (flag, or its environment variable) sets its kernel
// setting for the whole process, which checkpoints record under `key`; a bad value is refused with
// exit 2 before any work. default_value: the setting without the option; other: another accepted
// value.
namespace {
void expect_process_option(const std::string& flag, const std::string& env, const std::string& key,
                           const std::string& bad, const std::string& default_value, const std::string& other) {
  ipress::testing::TempDir dir;
  const std::string common = " pretrain-ast --preset ast-tiny --steps 1 --batch 2 --valid-per-class 1 --threads 2 --out ";
  auto r = run_command(ipress_binary() + " " + flag + " " + bad + common + dir.file("bad.safetensors"));
  EXPECT_EQ(r.exit_code, 2) << flag;
  EXPECT_NE(r.output.find(flag), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir.file("bad.safetensors")));
  struct Case {
    std::string prefix, suffix, expected;
  };
  const Case cases[] = {{"", "", default_value}, {"", " " + flag + " " + other, other}, {env + "=" + other + " ", "", other}};
  int i = 0;
  for (const Case& c : cases) {
    const std::string out = dir.file("ast" + std::to_string(i++) + ".safetensors");
    r = run_command(c.prefix + ipress_binary() + c.suffix + common + out);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(ipress::io::read_safetensors(out).metadata.at(key), c.expected) << c.prefix << c.suffix;
  }
}
}  // namespace

// --matmul-precision (or IPRESS_MATMUL_PRECISION): kernels::MatmulPrecision.
TEST(Cli, MatmulPrecisionIsRecordedAndValidated) {
  expect_process_option("--matmul-precision", "IPRESS_MATMUL_PRECISION", "ipress.matmul_precision", "bf16", "highest",
                        "medium");
}

// --conv-algorithm (or IPRESS_CONV_ALGORITHM): kernels::ConvAlgorithm.
TEST(Cli, ConvAlgorithmIsRecordedAndValidated) {
  expect_process_option("--conv-algorithm", "IPRESS_CONV_ALGORITHM", "ipress.conv_algorithm", "fft", "winograd-4x4",
                        "gemm");
}
