// A full disk (RLIMIT_FSIZE with SIGXFSZ ignored: writes past the limit fail with EFBIG, as with
// ENOSPC on a full filesystem): one clear error naming the file and the reason, exit status 1 and
// no crash, nothing at the final path, an existing output untouched, and the run resumable once
// there is room again. A read-only filesystem (a read-only tmpfs, where the test may mount one):
// one clear error naming the path, exit status 1, nothing written.
#include <gtest/gtest.h>
#include <sys/mount.h>

#include <filesystem>

#include "ipress/data/dataset.h"
#include "support/kill.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

namespace fs = std::filesystem;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;
using ipress::testing::run_with_file_limit;
using ipress::testing::TempDir;

TEST(DiskFull, CollectFailsCleanlyAndResumesWhenThereIsRoom) {
  TempDir dir;
  const std::string out = dir.file("demos.h5");
  const std::vector<std::string> args = {"collect", "--image-size", "48x64", "--episodes", "4", "--threads", "2",
                                         "--seed", "3", "--out", out};
  auto r = run_with_file_limit(args, 200 * 1024);
  EXPECT_EQ(r.exit_code, 1) << r.output;  // not a crash (libhdf5 would crash tearing down after it)
  EXPECT_NE(r.output.find("demos.h5.parts/demo_"), std::string::npos) << "the message names the file: " << r.output;
  EXPECT_NE(r.output.find("File too large"), std::string::npos) << "and why: " << r.output;
  EXPECT_EQ(r.output.find("HDF5-DIAG"), std::string::npos) << "libhdf5's own stack traces stay silent: " << r.output;
  EXPECT_FALSE(fs::exists(out));
  std::string cmd = ipress_binary();
  for (const auto& a : args) cmd += " '" + a + "'";
  const auto again = run_command(cmd + " --resume");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_EQ(ipress::data::DatasetReader(out).episodes().size(), 4u);
}

TEST(DiskFull, AFailedOverwriteLeavesTheExistingOutputAsItWas) {
  TempDir dir;
  const std::string out = dir.file("eval.h5");
  const std::vector<std::string> args = {"evaluate", "--expert", "--image-size", "24x32", "--rollouts", "2",
                                         "--threads", "2", "--seed", "5", "--out", out, "--overwrite"};
  std::string cmd = ipress_binary();
  for (const auto& a : args) cmd += " '" + a + "'";
  auto r = run_command(cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto size = fs::file_size(out);
  r = run_with_file_limit(args, 64 * 1024);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("File too large"), std::string::npos) << r.output;
  EXPECT_EQ(fs::file_size(out), size) << "the finished file is replaced only by a complete one";
  EXPECT_NO_THROW(ipress::data::validate_dataset(out));
}

TEST(DiskFull, TrainPolicyNamesTheCheckpointThatCouldNotBeWritten) {
  TempDir dir;
  auto r = run_command(ipress_binary() + " collect --image-size 24x32 --episodes 2 --threads 2 --seed 5 --out " +
                       dir.file("demos.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string out = dir.file("policy.safetensors");
  r = run_with_file_limit({"train-policy", "--data", dir.file("demos.h5"), "--strategy", "oracle", "--encoder", "tiny",
                           "--steps", "3", "--batch", "2", "--threads", "2", "--out", out},
                          16 * 1024);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("policy.safetensors"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("File too large"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  for (const auto& e : fs::directory_iterator(dir.path)) EXPECT_NE(e.path().extension(), ".tmp") << e.path();
}

TEST(ReadOnly, EveryStageNamesThePathItCannotWrite) {
  TempDir dir;
  const std::string ro = dir.file("ro");
  fs::create_directories(ro);
  // Permissions do not stop root (the tests' usual user here), a read-only mount does.
  if (::mount("tmpfs", ro.c_str(), "tmpfs", MS_RDONLY, "size=1m") != 0)
    GTEST_SKIP() << "cannot mount a read-only tmpfs here (not root?)";
  struct Unmount {
    std::string path;
    ~Unmount() { ::umount2(path.c_str(), MNT_DETACH); }
  } unmount{ro};  // also when an assertion ends the test early, so the temporary directory goes
  auto r = run_command(ipress_binary() + " collect --image-size 24x32 --episodes 2 --threads 2 --seed 5 --out " +
                       dir.file("demos.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  struct Case {
    std::string args, names;
  };
  const std::vector<Case> cases = {
      {"collect --image-size 24x32 --episodes 2 --out " + ro + "/d.h5", ro + "/d.h5"},
      {"evaluate --expert --image-size 24x32 --rollouts 1 --out " + ro + "/e.h5", ro + "/e.h5"},
      {"train-policy --data " + dir.file("demos.h5") + " --strategy oracle --encoder tiny --steps 2 --batch 2 --out " +
           ro + "/p.safetensors",
       ro + "/p.safetensors"},
      {"pipeline --preset micro --out " + ro + "/run", ro + "/run"},
  };
  for (const Case& c : cases) {
    r = run_command(ipress_binary() + " " + c.args);
    EXPECT_EQ(r.exit_code, 1) << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.names), std::string::npos) << "the message names the path: " << r.output;
    EXPECT_NE(r.output.find("ipress: error:"), std::string::npos) << r.output;
  }
  EXPECT_TRUE(fs::is_empty(ro)) << "nothing written";
}
