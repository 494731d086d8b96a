// Kill -9, SIGTERM and Ctrl-C, and resume, stage by stage through the tool: finetune-ast, train-policy and the pipeline
// are SIGKILLed once their first checkpoint (or stage) is on disk; the rerun (with --resume where
// the stage has it) completes, nothing half-written is left at the final path in between, resuming
// a finished output says so, and the final files equal an uninterrupted run's byte for byte (the
// stages are deterministic for a seed and thread count). collect and evaluate have their own kill
// tests (collect_test, evaluate_test); bench/RESULTS.md ("Reliability") has >= 20 random kill
// points per stage (scripts/reliability/kill_points.sh).
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "ipress/data/dataset.h"
#include "ipress/io/checkpoint.h"
#include "support/kill.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

namespace fs = std::filesystem;
using ipress::testing::ipress_binary;
using ipress::testing::run_and_kill_when;
using ipress::testing::run_command;
using ipress::testing::TempDir;

namespace {

std::string bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// args with --out out appended.
std::vector<std::string> with(std::vector<std::string> args, const std::string& out) {
  args.insert(args.end(), {"--out", out});
  return args;
}

// The shell command line of `ipress args...`.
std::string line(const std::vector<std::string>& args) {
  std::string s = ipress_binary();
  for (const auto& x : args) s += " '" + x + "'";
  return s;
}

// Two episode files with the same episodes, stream for stream (HDF5 files themselves may differ in
// bytes: object headers record times).
void expect_same_episodes(const fs::path& a, const fs::path& b) {
  const ipress::data::DatasetReader x(a.string()), y(b.string());
  ASSERT_EQ(x.episodes(), y.episodes()) << a << " vs " << b;
  for (const std::string& e : x.episodes()) {
    const auto u = x.load(e), v = y.load(e);
    EXPECT_EQ(u.actions, v.actions) << a << " " << e;
    EXPECT_EQ(u.wrist_rgb, v.wrist_rgb) << a << " " << e;
    EXPECT_EQ(u.mic, v.mic) << a << " " << e;
    EXPECT_EQ(u.wrench, v.wrench) << a << " " << e;
    EXPECT_EQ(u.policy_input, v.policy_input) << a << " " << e;
    EXPECT_EQ(u.success, v.success) << a << " " << e;
    EXPECT_EQ(u.peak_fz_n, v.peak_fz_n) << a << " " << e;
  }
  EXPECT_EQ(x.mask("train"), y.mask("train"));
}

// A tiny dataset and generic AST shared by the stages' tests.
class KillResume : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    const std::string bin = ipress_binary();
    auto r = run_command(bin + " collect --image-size 24x32 --episodes 3 --threads 2 --valid-fraction 0.34 --seed 5 --out " +
                         dir_->file("demos.h5"));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    r = run_command(bin + " pretrain-ast --preset ast-tiny --steps 2 --batch 2 --valid-per-class 1 --threads 2 --out " +
                    dir_->file("gen.safetensors"));
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static std::string file(const std::string& name) { return dir_->file(name); }
  static TempDir* dir_;
};
TempDir* KillResume::dir_ = nullptr;

}  // namespace

TEST_F(KillResume, FinetuneAstResumesAfterTheLastEpochToTheSameDetector) {
  const std::vector<std::string> args = {"finetune-ast", "--data", file("demos.h5"), "--init", file("gen.safetensors"),
                                         "--epochs", "6", "--max-steps-per-epoch", "3", "--batch", "2", "--threads", "2"};
  const std::string ref = file("ft_ref/click.safetensors"), out = file("ft_kill/click.safetensors");
  fs::create_directories(fs::path(ref).parent_path());
  fs::create_directories(fs::path(out).parent_path());
  auto r = run_command(line(with(args, ref)));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // killed once the first epoch's checkpoint is written (the output exists from then on, as a
  // checkpoint that --resume continues; finetune-ast's output is complete after every epoch)
  const auto k = run_and_kill_when(with(args, out), [&] { return fs::exists(out); });
  ASSERT_TRUE(k.killed) << "finetune-ast ended before it could be killed";
  // what is at the final path is a complete checkpoint (of the last finished epoch)
  EXPECT_NO_THROW(ipress::io::read_checkpoint_meta(out));
  r = run_command(line(with(args, out)) + " --resume");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(bytes(out), bytes(ref)) << "the resumed detector differs from the uninterrupted one";
}

TEST_F(KillResume, TrainPolicyRedoesAtMostOneCheckpointIntervalAndEndsEqual) {
  const std::vector<std::string> args = {"train-policy", "--data", file("demos.h5"), "--strategy", "oracle",
                                         "--encoder", "tiny", "--steps", "60", "--checkpoint-every", "10",
                                         "--batch", "4", "--threads", "2", "--seed", "3"};
  const std::string ref = file("tp_ref/policy.safetensors"), out = file("tp_kill/policy.safetensors");
  fs::create_directories(fs::path(ref).parent_path());
  fs::create_directories(fs::path(out).parent_path());
  auto r = run_command(line(with(args, ref)));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string state = out + ".train.safetensors";
  const auto k = run_and_kill_when(with(args, out), [&] { return fs::exists(state); });
  ASSERT_TRUE(k.killed) << "train-policy ended before it could be killed";
  EXPECT_FALSE(fs::exists(out)) << "an interrupted training must leave no file that looks like a finished policy";
  r = run_command(line(with(args, out)) + " --resume");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(bytes(out), bytes(ref)) << "the resumed policy differs from the uninterrupted one";
  EXPECT_EQ(bytes(out + ".log.jsonl"), bytes(ref + ".log.jsonl"));
  // resuming the finished training says so and leaves the policy as it is
  r = run_command(line(with(args, out)) + " --resume");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("already: nothing to do"), std::string::npos) << r.output;
  EXPECT_EQ(bytes(out), bytes(ref));
}

TEST_F(KillResume, PipelineRerunAfterAKillEndsWithTheSameOutputs) {
  // The two runs in sibling directories with the same relative --out, so the paths recorded inside
  // the files are the same.
  const fs::path a = file("pipe_ref"), b = file("pipe_kill");
  fs::create_directories(a);
  fs::create_directories(b);
  const std::string cmd = ipress_binary() + " pipeline --preset micro --threads 2 --out run --strategies oracle,soft-sensor";
  auto r = run_command("cd '" + a.string() + "' && " + cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // killed inside the fine-tuning (after collect and pretrain-ast are recorded done)
  const fs::path record = b / "run" / ".pipeline" / "pretrain-ast.json";
  const fs::path cwd = fs::current_path();
  fs::current_path(b);
  const auto k = run_and_kill_when({"pipeline", "--preset", "micro", "--threads", "2", "--out", "run", "--strategies",
                                    "oracle,soft-sensor"},
                                   [&] { return bytes(record).find("\"done\"") != std::string::npos; });
  fs::current_path(cwd);
  ASSERT_TRUE(k.killed) << "the pipeline ended before it could be killed";
  r = run_command("cd '" + b.string() + "' && " + cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("skipped: up to date"), std::string::npos) << "the stages done before the kill are kept";
  for (const char* f : {"ast_generic.safetensors", "ast_click.safetensors", "policy_oracle.safetensors",
                        "policy_soft-sensor.safetensors"})
    EXPECT_EQ(bytes(b / "run" / f), bytes(a / "run" / f)) << f;
  for (const char* f : {"demos.h5", "eval_oracle.h5", "eval_soft-sensor.h5"}) expect_same_episodes(a / "run" / f, b / "run" / f);
}

// SIGTERM (what a job scheduler sends) and Ctrl-C: the stage stops at its next safe point, saves
// what it can, leaves no temporary behind, exits with 128 + the signal and a message saying how
// to resume; the resumed run ends equal to an uninterrupted one.
TEST_F(KillResume, SigtermDuringTrainingSavesTheStateAndTheResumeEndsEqual) {
  const std::vector<std::string> args = {"train-policy", "--data", file("demos.h5"), "--strategy", "oracle",
                                         "--encoder", "tiny", "--steps", "150", "--checkpoint-every", "1000",
                                         "--batch", "4", "--threads", "2", "--seed", "4"};
  const std::string ref = file("term_ref/policy.safetensors"), out = file("term/policy.safetensors");
  fs::create_directories(fs::path(ref).parent_path());
  fs::create_directories(fs::path(out).parent_path());
  auto r = run_command(line(with(args, ref)));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // stopped a while into the training (no checkpoint until the end: the stop request saves one)
  const auto t0 = std::chrono::steady_clock::now();
  const auto s = ipress::testing::run_and_signal_when(
      with(args, out), [&] { return std::chrono::steady_clock::now() - t0 > std::chrono::milliseconds(1500); }, SIGTERM);
  ASSERT_TRUE(s.signalled) << "train-policy ended before the signal: " << s.output;
  EXPECT_EQ(s.exit_code, 128 + SIGTERM) << s.output;
  EXPECT_NE(s.output.find("stopped by SIGTERM at step"), std::string::npos) << s.output;
  EXPECT_NE(s.output.find("--resume"), std::string::npos) << s.output;
  EXPECT_FALSE(fs::exists(out)) << "a stopped training leaves no file that looks like a finished policy";
  EXPECT_TRUE(fs::exists(out + ".train.safetensors"));
  for (const auto& e : fs::directory_iterator(fs::path(out).parent_path()))
    EXPECT_NE(e.path().extension(), ".tmp") << e.path();
  r = run_command(line(with(args, out)) + " --resume");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(bytes(out), bytes(ref)) << "the resumed policy differs from the uninterrupted one";
  EXPECT_EQ(bytes(out + ".log.jsonl"), bytes(ref + ".log.jsonl")) << "the log, its running mean over the stop included";
}

TEST_F(KillResume, SigintDuringCollectKeepsTheFinishedEpisodes) {
  const std::string out = file("int/demos.h5");
  fs::create_directories(fs::path(out).parent_path());
  const std::vector<std::string> args = {"collect", "--image-size", "48x64", "--episodes", "8", "--threads", "2",
                                         "--seed", "11", "--out", out};
  const auto s = ipress::testing::run_and_signal_when(args, [&] {
    std::error_code ec;
    if (!fs::exists(out + ".parts", ec)) return false;
    for (const auto& e : fs::directory_iterator(out + ".parts", ec))
      if (e.path().extension() == ".h5") return true;
    return false;
  }, SIGINT);
  ASSERT_TRUE(s.signalled) << s.output;
  EXPECT_EQ(s.exit_code, 128 + SIGINT) << s.output;
  EXPECT_NE(s.output.find("stopped by SIGINT (Ctrl-C) with"), std::string::npos) << s.output;
  EXPECT_NE(s.output.find("--resume"), std::string::npos) << s.output;
  EXPECT_FALSE(fs::exists(out));
  auto r = run_command(line(args) + " --resume");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(ipress::data::DatasetReader(out).episodes().size(), 8u);
}
