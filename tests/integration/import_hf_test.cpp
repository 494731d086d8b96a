// `ipress pretrain-ast --import-hf` on the Hugging Face layout fixture (tests/fixtures/hf_ast_small:
// model.safetensors + config.json, written by scripts/make_golden.py): the ipress checkpoint it
// writes reproduces PyTorch's logits of the imported model (rtol 1e-4), keeps the class names, and
// a config ipress cannot build is one clear error with no output file.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "ipress/ast/click_detector.h"
#include "ipress/core/autograd.h"
#include "support/golden.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

namespace {
using namespace ipress;
using namespace ipress::testing;
namespace fs = std::filesystem;

const fs::path kFixture = fs::path(IPRESS_FIXTURES_DIR) / "hf_ast_small";

TEST(ImportHf, CheckpointFromTheCliMatchesPyTorch) {
  TempDir tmp;
  const std::string out = (tmp.path / "ast_imported.safetensors").string();
  const CommandResult r =
      run_command(ipress_binary() + " pretrain-ast --import-hf " + (kFixture / "model.safetensors").string() + " --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ast::AstCheckpoint ck = ast::load_ast_checkpoint(out);
  EXPECT_EQ(ck.task, "generic");
  ASSERT_EQ(ck.classes.size(), 7u);
  EXPECT_EQ(ck.classes[0], "Speech");
  EXPECT_EQ(ck.model->config().hidden_size, 32);
  const io::SafetensorsFile expected = golden::load_fixture("hf_ast_small/expected.safetensors");
  NoGradGuard ng;
  const nn::AstOutput o = ck.model->forward(golden::closed_form("input.fbank", {1, 298, 128}, 1.0, 0.0));
  EXPECT_TRUE(golden::all_close(o.logits, golden::tensor(expected, "logits"), 1e-4, 1e-5));
  EXPECT_TRUE(golden::all_close(o.embedding, golden::tensor(expected, "embedding"), 1e-4, 1e-5));
}

TEST(ImportHf, UnbuildableConfigIsOneClearError) {
  TempDir tmp;
  fs::copy_file(kFixture / "model.safetensors", tmp.path / "model.safetensors");
  std::ifstream in(kFixture / "config.json");
  std::string cfg((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t at = cfg.find("\"intermediate_size\": 128");
  ASSERT_NE(at, std::string::npos);
  cfg.replace(at, std::string("\"intermediate_size\": 128").size(), "\"intermediate_size\": 100");
  std::ofstream(tmp.path / "config.json") << cfg;
  const std::string out = (tmp.path / "x.safetensors").string();
  const CommandResult r =
      run_command(ipress_binary() + " pretrain-ast --import-hf " + (tmp.path / "model.safetensors").string() + " --out " + out);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("config.json"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("intermediate_size"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
