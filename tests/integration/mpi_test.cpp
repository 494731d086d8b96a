// `mpirun -np 2 ipress ...` (issue #21): data-parallel training follows the one-process run at the
// same global batch, split collect / evaluate / features write byte-for-byte the one-process file,
// a rank that dies or fails ends the job with a clear message and no finished-looking output, and a
// killed job resumes. Skipped when the build has no MPI or mpirun is missing (scripts/test.sh
// installs OpenMPI and allows mpirun as root).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "ipress/base/dist.h"
#include "ipress/io/safetensors.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

namespace fs = std::filesystem;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;

namespace {

bool mpi_usable() { return ipress::dist::built_with_mpi() && run_command("command -v mpirun").exit_code == 0; }

std::string mpirun(int ranks) {
  return "mpirun -np " + std::to_string(ranks) + " --oversubscribe --bind-to none " + ipress_binary();
}

std::string bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

std::vector<double> logged_losses(const std::string& log) {
  std::vector<double> out;
  std::ifstream in(log);
  for (std::string line; std::getline(in, line);) out.push_back(nlohmann::json::parse(line).at("loss").get<double>());
  return out;
}

// || a - b || over every float tensor of two checkpoints with the same names.
double distance(const std::string& a, const std::string& b) {
  const auto fa = ipress::io::read_safetensors(a), fb = ipress::io::read_safetensors(b);
  double sq = 0;
  for (const auto& name : fa.names()) {
    if (fa.at(name).dtype != ipress::io::DType::F32) continue;  // optimiser step counts
    const auto va = fa.get_f32(name).values, vb = fb.get_f32(name).values;
    EXPECT_EQ(va.size(), vb.size()) << name;
    for (size_t i = 0; i < va.size() && i < vb.size(); ++i) sq += double(va[i] - vb[i]) * double(va[i] - vb[i]);
  }
  return std::sqrt(sq);
}

class Mpi : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!mpi_usable()) return;
    // OpenMPI refuses to start as root unless told (scripts/test.sh says so too; ctest alone may not)
    if (::geteuid() == 0) {
      ::setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 0);
      ::setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 0);
    }
    dir_ = new ipress::testing::TempDir;
    demos_ = dir_->file("demos.h5");
    const auto r = run_command(ipress_binary() + " collect --episodes 6 --seed 11 --image-size 24x32 --threads 2 "
                               "--valid-fraction 0.34 --out " + demos_);
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override {
    if (!mpi_usable()) GTEST_SKIP() << "built without MPI or no mpirun";
  }
  static std::string train_args(int steps, uint64_t seed) {
    return " train-policy --data " + demos_ + " --strategy oracle --preset quick --encoder tiny --down-dims 16,32,64 "
           "--batch 8 --lr 3e-4 --warmup-steps 5 --log-every 5 --val-every 10 --threads 1 --steps " +
           std::to_string(steps) + " --seed " + std::to_string(seed);
  }
  static ipress::testing::TempDir* dir_;
  static std::string demos_;
};
ipress::testing::TempDir* Mpi::dir_ = nullptr;
std::string Mpi::demos_;

// Two ranks of 4 samples each against one process with 8, same seed. What may differ is only the
// order of float32 sums (the batch's gradient summed as two halves; GEMMs over 4 rows instead of
// 8): about 2^-24 relative per rounding, which the steps then carry on. So the logged losses agree
// to 1e-5 relative (observed ~1e-7; a rank that drew other samples or noise is off by ~1e-2), and
// the final weights differ by far less than another seed's: ||w1 - w2|| <= 1e-3 ||w1 - w_seed'||
// (observed ~2e-6, the same as between 1 and 2 threads in one process).
TEST_F(Mpi, TwoRankTrainingFollowsTheOneProcessRunAtTheSameGlobalBatch) {
  ipress::testing::TempDir tmp;
  const std::string one = tmp.file("one.safetensors"), two = tmp.file("two.safetensors"),
                    other = tmp.file("other.safetensors");
  auto r = run_command(ipress_binary() + train_args(40, 42) + " --out " + one);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_command(mpirun(2) + train_args(40, 42) + " --out " + two);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("2 ranks"), std::string::npos) << r.output;  // rank 0's reduction line
  r = run_command(ipress_binary() + train_args(40, 43) + " --out " + other);
  ASSERT_EQ(r.exit_code, 0) << r.output;

  const std::vector<double> l1 = logged_losses(one + ".log.jsonl"), l2 = logged_losses(two + ".log.jsonl");
  ASSERT_EQ(l1.size(), 8u);
  ASSERT_EQ(l1.size(), l2.size());
  for (size_t i = 0; i < l1.size(); ++i) EXPECT_NEAR(l2[i], l1[i], 1e-5 * std::abs(l1[i])) << "log row " << i;
  const double d_ranks = distance(one, two), d_seed = distance(one, other);
  EXPECT_GT(d_seed, 0);
  EXPECT_LE(d_ranks, 1e-3 * d_seed) << "2 ranks moved the weights " << d_ranks << " from one process; another seed "
                                    << d_seed;
  EXPECT_EQ(ipress::io::read_safetensors(two).metadata.at("ranks"), "2");
}

// finetune-ast's epochs (and its per-epoch validation, split by batches) the same way.
TEST_F(Mpi, TwoRankFineTuningFollowsTheOneProcessRun) {
  ipress::testing::TempDir tmp;
  const std::string init = tmp.file("generic.safetensors");
  auto r = run_command(ipress_binary() + " pretrain-ast --preset ast-tiny --tstride 10 --steps 4 --batch 4 "
                       "--valid-per-class 1 --threads 1 --seed 3 --out " + init);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // ... and pretrain-ast itself: 2 ranks give the one-process encoder to summation order
  r = run_command(mpirun(2) + " pretrain-ast --preset ast-tiny --tstride 10 --steps 4 --batch 4 --valid-per-class 1 "
                  "--threads 1 --seed 3 --out " + tmp.file("generic2.safetensors"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto ft = [&](const std::string& launcher, const std::string& name, int seed) {
    return run_command(launcher + " finetune-ast --data " + demos_ + " --init " + init +
                       " --preset quick --epochs 2 --batch 4 --max-steps-per-epoch 4 --no-probe --threads 1 --seed " +
                       std::to_string(seed) + " --out " + tmp.file(name + ".safetensors") + " --report " +
                       tmp.file(name + ".json"));
  };
  r = ft(ipress_binary(), "one", 5);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = ft(mpirun(2), "two", 5);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = ft(ipress_binary(), "other", 6);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto report = [&](const std::string& name) { return nlohmann::json::parse(bytes_of(tmp.file(name + ".json"))); };
  const auto e1 = report("one").at("epoch_loss").get<std::vector<double>>(),
             e2 = report("two").at("epoch_loss").get<std::vector<double>>();
  ASSERT_EQ(e1.size(), 2u);
  ASSERT_EQ(e2.size(), 2u);
  for (size_t i = 0; i < 2; ++i) EXPECT_NEAR(e2[i], e1[i], 1e-5 * std::abs(e1[i])) << "epoch " << i;
  EXPECT_LE(distance(tmp.file("one.safetensors"), tmp.file("two.safetensors")),
            1e-3 * distance(tmp.file("one.safetensors"), tmp.file("other.safetensors")));
  r = run_command(ipress_binary() + " pretrain-ast --preset ast-tiny --tstride 10 --steps 4 --batch 4 --valid-per-class 1 "
                  "--threads 1 --seed 4 --out " + tmp.file("generic_seed4.safetensors"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_LE(distance(init, tmp.file("generic2.safetensors")), 1e-3 * distance(init, tmp.file("generic_seed4.safetensors")))
      << "pretrain-ast over 2 ranks moved the encoder away from the one-process one";
}

// Episodes and windows split over ranks: the file rank 0 writes is the one-process file, byte for
// byte (every episode has its own seed; HDF5 objects carry no timestamps).
TEST_F(Mpi, TwoRankCollectEvaluateAndFeaturesWriteTheOneProcessFile) {
  ipress::testing::TempDir tmp;
  const std::string c = " collect --episodes 5 --seed 3 --image-size 24x32 --valid-fraction 0.2 --threads 1 --out ";
  auto r = run_command(ipress_binary() + c + tmp.file("c1.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_command(mpirun(2) + c + tmp.file("c2.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(bytes_of(tmp.file("c1.h5")), bytes_of(tmp.file("c2.h5"))) << "collect";
  EXPECT_FALSE(fs::exists(tmp.file("c2.h5.parts")));

  const std::string e = " evaluate --expert --rollouts 5 --time-limit 6 --seed 5 --image-size 24x32 --threads 1 --out ";
  r = run_command(ipress_binary() + e + tmp.file("e1.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_command(mpirun(2) + e + tmp.file("e2.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(bytes_of(tmp.file("e1.h5")), bytes_of(tmp.file("e2.h5"))) << "evaluate";

  r = run_command(ipress_binary() + " pretrain-ast --preset ast-tiny --tstride 10 --steps 2 --batch 2 --valid-per-class 1 "
                  "--threads 1 --seed 3 --out " + tmp.file("ast.safetensors"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string f = " features --data " + demos_ + " --ast " + tmp.file("ast.safetensors") + " --batch 16 --threads 1 --out ";
  r = run_command(ipress_binary() + f + tmp.file("f1.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_command(mpirun(2) + f + tmp.file("f2.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(bytes_of(tmp.file("f1.h5")), bytes_of(tmp.file("f2.h5"))) << "features";
}

// A rank that fails (here: rank 1 cannot read its dataset) ends the job: non-zero, its message names
// the rank and the file, and rank 0 leaves no output.
TEST_F(Mpi, ARankThatFailsEndsTheJobNamingTheRankAndTheProblem) {
  ipress::testing::TempDir tmp;
  const std::string out = tmp.file("p.safetensors"), missing = tmp.file("only-on-rank-0.h5");
  const std::string cmd = "mpirun -np 2 --oversubscribe --bind-to none sh -c 'D=" + demos_ +
                          "; [ \"$OMPI_COMM_WORLD_RANK\" = 1 ] && D=" + missing + "; exec " + ipress_binary() +
                          " train-policy --data $D --strategy oracle --preset quick --encoder tiny --down-dims 16,32,64 "
                          "--batch 8 --steps 2000 --threads 1 --out " + out + "'";
  const auto r = run_command(cmd);
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("rank 1 of 2"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("only-on-rank-0.h5"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

// A rank killed mid-training (SIGKILL once the first checkpoint is written) fails the job with
// mpirun's notice, leaves no policy at --out, and `--resume` under mpirun finishes it with exactly
// the weights of an uninterrupted 2-rank run (every step draws from its own stream; rank 0's train
// state carries weights, optimiser and step).
TEST_F(Mpi, AKilledJobFailsCleanlyAndResumesToTheUninterruptedResult) {
  ipress::testing::TempDir tmp;
  const std::string out = tmp.file("p.safetensors"), ref = tmp.file("ref.safetensors");
  const std::string args = train_args(300, 9) + " --checkpoint-every 20";
  auto r = run_command(mpirun(2) + args + " --out " + ref);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string killer = "mpirun -np 2 --oversubscribe --bind-to none sh -c 'if [ \"$OMPI_COMM_WORLD_RANK\" = 1 ]; "
                             "then (while [ ! -e " + out + ".train.safetensors ]; do sleep 0.02; done; kill -9 $$) & fi; "
                             "exec " + ipress_binary() + args + " --out " + out + "'";
  r = run_command(killer);
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("signal 9"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out)) << "a killed job left a finished-looking policy";
  ASSERT_TRUE(fs::exists(out + ".train.safetensors"));
  r = run_command(mpirun(2) + args + " --out " + out + " --resume");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(distance(out, ref), 0.0);
  EXPECT_EQ(bytes_of(out + ".log.jsonl"), bytes_of(ref + ".log.jsonl"));
}

// `pipeline --launcher`: the micro experiment with every splitting stage launched through mpirun,
// one at a time; the dry run shows the launcher before each command, the run completes, and its
// demonstrations are the one-process `collect`'s bytes.
TEST_F(Mpi, ThePipelineRunsItsStagesThroughTheLauncher) {
  ipress::testing::TempDir tmp;
  const std::string launcher = "mpirun -np 2 --oversubscribe --bind-to none";
  const std::string run = " pipeline --preset micro --threads 1 --out " + tmp.file("run") + " --launcher '" + launcher + "'";
  auto r = run_command(ipress_binary() + run + " --dry-run");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find(launcher + " ipress collect"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(launcher + " ipress train-policy"), std::string::npos) << r.output;
  r = run_command(ipress_binary() + run);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("running 1 stages, 1 at a time"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(tmp.file("run/report/report.md")));
  const auto record = nlohmann::json::parse(bytes_of(tmp.file("run/run.json")));
  EXPECT_EQ(record.at("launcher").get<std::string>(), launcher);
  // the collect stage's own command, run as one process, gives the launched stage's file
  r = run_command(ipress_binary() + " pipeline --preset micro --threads 1 --out " + tmp.file("run") + " --dry-run");
  const auto at = r.output.find("ipress collect");
  ASSERT_NE(at, std::string::npos) << r.output;
  std::string cmd = r.output.substr(at + 7, r.output.find('\n', at) - at - 7);
  const std::string out_flag = "--out " + tmp.file("run/demos.h5");
  ASSERT_NE(cmd.find(out_flag), std::string::npos) << cmd;
  cmd.replace(cmd.find(out_flag), out_flag.size(), "--out " + tmp.file("one.h5"));
  r = run_command(ipress_binary() + " " + cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(bytes_of(tmp.file("one.h5")), bytes_of(tmp.file("run/demos.h5")));
}

// A command that does not split its work over ranks refuses to run N times. (That a build with MPI
// started without a launcher is one plain process, every other test here shows: their one-process
// runs are the references.)
TEST_F(Mpi, ACommandThatDoesNotSplitRefusesToRunUnderMpirun) {
  const auto p = run_command(mpirun(2) + " inspect " + demos_);
  EXPECT_EQ(p.exit_code, 2) << p.output;
  EXPECT_NE(p.output.find("does not split its work over MPI ranks"), std::string::npos) << p.output;
}

}  // namespace
