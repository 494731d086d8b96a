// `ipress evaluate` end to end (small images, few rollouts): the scripted expert scores 100 %, the
// file validates and `wasserstein-report` accepts it against a collected expert dataset of the same
// cell; bad input gets a clear message, a non-zero exit and no output file; a SIGKILLed run leaves
// no file at its final name and resumes to the same file as an uninterrupted run.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "ipress/data/dataset.h"
#include "support/kill.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

namespace fs = std::filesystem;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;

namespace {

using ipress::testing::TempDir;

const std::string kSmall = " --image-size 24x32";

ipress::testing::CommandResult evaluate(const std::string& args) {
  return run_command(ipress_binary() + " evaluate" + kSmall + " " + args);
}

}  // namespace

TEST(EvaluateCli, ExpertScoresFullMarksAndTheReportAcceptsIt) {
  TempDir dir;
  auto r = run_command(ipress_binary() + " collect" + kSmall + " --episodes 2 --threads 2 --seed 3 --out " +
                       dir.file("demos.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = evaluate("--expert --rollouts 3 --threads 2 --seed 4 --video-first 1 --out " + dir.file("eval.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("expert: 3 rollouts, SR 100%"), std::string::npos) << r.output;
  ASSERT_NO_THROW(ipress::data::validate_dataset(dir.file("eval.h5")));
  {
    ipress::data::DatasetReader demos(dir.file("demos.h5")), ev(dir.file("eval.h5"));
    EXPECT_EQ(demos.info().env_json, ev.info().env_json);  // the same cell and expert settings
    for (const auto& name : ev.episodes()) EXPECT_TRUE(ev.meta(name).success) << name;
  }
  r = run_command(ipress_binary() + " wasserstein-report --expert " + dir.file("demos.h5") + " --eval " +
                  dir.file("eval.h5") + " --out " + dir.file("report"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir.file("report/report.json")));

  // another cell (image size) -> the report refuses the pair
  r = run_command(ipress_binary() + " evaluate --image-size 24x36 --expert --rollouts 1 --out " + dir.file("other.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_command(ipress_binary() + " wasserstein-report --expert " + dir.file("demos.h5") + " --eval " +
                  dir.file("other.h5") + " --out " + dir.file("report2"));
  EXPECT_NE(r.exit_code, 0) << r.output;

  // existing output without --overwrite: refused and kept; with it: replaced
  r = evaluate("--expert --rollouts 1 --out " + dir.file("eval.h5"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("already exists (pass --overwrite"), std::string::npos) << r.output;
  {
    ipress::data::DatasetReader ev(dir.file("eval.h5"));
    EXPECT_EQ(ev.episodes().size(), 3u);
  }
}

TEST(EvaluateCli, BadInputIsRefusedWithoutOutput) {
  TempDir dir;
  const std::string out = dir.file("e.h5");
  auto r = evaluate("--expert --rollouts 0 --out " + out);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("--rollouts must be >= 1"), std::string::npos) << r.output;

  r = evaluate("--policy " + dir.file("missing.safetensors") + " --out " + out);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("missing.safetensors: policy checkpoint not found"), std::string::npos) << r.output;

  // a file that is not a policy checkpoint (an AST weight file)
  r = evaluate("--policy " + std::string(IPRESS_FIXTURES_DIR) + "/ast_tiny.safetensors --out " + out);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("ast_tiny.safetensors"), std::string::npos) << r.output;

  { std::ofstream(dir.file("junk.safetensors")) << "not a checkpoint"; }
  r = evaluate("--policy " + dir.file("junk.safetensors") + " --out " + out);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("junk.safetensors"), std::string::npos) << r.output;

  r = evaluate("--expert --policy x.safetensors --out " + out);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("exactly one of --policy"), std::string::npos) << r.output;

  r = evaluate("--expert --rollouts 1 --out " + dir.file("no_dir/e.h5"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("does not exist"), std::string::npos) << r.output;

  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out + ".tmp"));
}

TEST(EvaluateCli, KilledRunLeavesNoIncompleteFileAndResumesToTheSameRollouts) {
  TempDir dir;
  const std::string ref = dir.file("ref.h5"), out = dir.file("k.h5");
  const std::string args = "--expert --rollouts 6 --threads 2 --seed 5 --video-first 2 --out ";
  auto r = evaluate(args + ref);
  ASSERT_EQ(r.exit_code, 0) << r.output;

  const std::string parts = out + ".parts";
  auto some_parts = [&] {
    int n = 0;
    std::error_code ec;
    if (fs::exists(parts, ec))
      for (const auto& e : fs::directory_iterator(parts, ec)) n += e.path().extension() == ".h5";
    return n >= 1;
  };
  const auto k = ipress::testing::run_and_kill_when({"evaluate", "--image-size", "24x32", "--expert", "--rollouts", "6",
                                                     "--threads", "2", "--seed", "5", "--video-first", "2", "--out", out},
                                                    some_parts);
  ASSERT_TRUE(k.killed) << "evaluate ended before it could be killed (status " << k.status << ")";
  EXPECT_FALSE(fs::exists(out)) << "a killed run must not leave a file at the final name";

  r = evaluate(args + out);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--resume"), std::string::npos) << r.output;
  r = evaluate("--expert --rollouts 6 --threads 2 --seed 6 --video-first 2 --resume --out " + out);
  EXPECT_NE(r.exit_code, 0) << "parts of another seed must not be mixed in";
  EXPECT_NE(r.output.find("other settings"), std::string::npos) << r.output;
  r = evaluate(args + out + " --resume");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(fs::exists(parts));
  ipress::data::validate_dataset(out);
  const ipress::data::DatasetReader a(ref), b(out);
  ASSERT_EQ(a.episodes(), b.episodes());
  for (const std::string& e : a.episodes()) {
    const auto x = a.load(e), y = b.load(e);
    EXPECT_EQ(x.actions, y.actions) << e;
    EXPECT_EQ(x.wrist_rgb, y.wrist_rgb) << e;
    EXPECT_EQ(x.mic, y.mic) << e;
    EXPECT_EQ(x.peak_fz_n, y.peak_fz_n) << e;
    EXPECT_EQ(a.meta(e).num_samples, b.meta(e).num_samples) << e;
  }
  EXPECT_EQ(a.file().open_group("data").attr_double("success_rate"), b.file().open_group("data").attr_double("success_rate"));
  // resuming the finished evaluation says so and succeeds; with other settings it is refused
  r = evaluate(args + out + " --resume");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("complete already"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("SR"), std::string::npos) << "the summary of the finished file: " << r.output;
  r = evaluate("--expert --rollouts 6 --threads 2 --seed 7 --video-first 2 --resume --out " + out);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("other settings"), std::string::npos) << r.output;
}
