// `ipress collect` end to end in the simulated cell (small images, few episodes): the file inspects
// clean, the same seed gives identical data whatever the thread count, another seed differs, bad
// input fails clearly, and a SIGKILLed run leaves no incomplete file and resumes.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "ipress/data/dataset.h"
#include "support/kill.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

namespace fs = std::filesystem;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;
using namespace ipress::data;

namespace {

using ipress::testing::TempDir;

const std::string kSmall = " --image-size 48x64";

ipress::testing::CommandResult collect(const std::string& args) {
  return run_command(ipress_binary() + " collect" + kSmall + " " + args);
}

bool same_data(const DatasetReader& a, const std::string& ea, const DatasetReader& b, const std::string& eb) {
  const auto x = a.load(ea), y = b.load(eb);
  return x.actions == y.actions && x.wrist_rgb == y.wrist_rgb && x.button_state == y.button_state &&
         x.eef_pos == y.eef_pos && x.mic == y.mic && x.wrench == y.wrench && x.seed == y.seed &&
         x.peak_fz_n == y.peak_fz_n && x.success == y.success && x.press_step == y.press_step;
}

}  // namespace

TEST(CollectCli, CollectsValidDataDeterministically) {
  TempDir dir;
  auto r = collect("--episodes 2 --seed 5 --threads 1 --out " + dir.file("a.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("collect: 2 episodes"), std::string::npos) << r.output;  // one summary line off a TTY
  EXPECT_FALSE(fs::exists(dir.file("a.h5.parts")));
  r = collect("--episodes 2 --seed 5 --threads 2 --out " + dir.file("b.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = collect("--episodes 1 --seed 6 --threads 1 --out " + dir.file("c.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;

  r = run_command(ipress_binary() + " inspect " + dir.file("a.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* s : {"kind:            demos", "episodes:        2", "schema check:    ok", "48x64", "tactile_12mm"})
    EXPECT_NE(r.output.find(s), std::string::npos) << s << "\n" << r.output;

  validate_dataset(dir.file("a.h5"));
  DatasetReader a(dir.file("a.h5")), b(dir.file("b.h5")), c(dir.file("c.h5"));
  ASSERT_EQ(a.episodes().size(), 2u);
  for (const std::string& e : a.episodes()) {
    EXPECT_TRUE(same_data(a, e, b, e)) << e << ": same seed, other thread count, different data";
    const EpisodeMeta m = a.meta(e);
    EXPECT_TRUE(m.success) << e;
    EXPECT_GT(m.peak_fz_n, 1.0) << e;
  }
  EXPECT_EQ(a.mask("train"), b.mask("train"));
  EXPECT_EQ(a.mask("valid"), b.mask("valid"));
  EXPECT_EQ(a.info().env_json, b.info().env_json);
  EXPECT_FALSE(same_data(a, "demo_0", c, "demo_0")) << "another seed gave the same episode";
}

TEST(CollectCli, BadInputFailsClearly) {
  TempDir dir;
  auto r = collect("--episodes 1 --button no_such_button --out " + dir.file("x.h5"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("no_such_button"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("tactile_12mm"), std::string::npos) << "should list the known types: " << r.output;
  r = collect("--episodes 1 --out /nonexistent_dir_ipress/x.h5");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("does not exist"), std::string::npos) << r.output;
  r = collect("--episodes 0 --out " + dir.file("x.h5"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--episodes must be >= 1"), std::string::npos) << r.output;
  r = run_command(ipress_binary() + " collect --episodes 1 --image-size 48 --out " + dir.file("x.h5"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--image-size"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir.file("x.h5")));
  std::FILE* f = std::fopen(dir.file("exists.h5").c_str(), "w");
  std::fputs("precious", f);
  std::fclose(f);
  r = collect("--episodes 1 --out " + dir.file("exists.h5"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("already exists"), std::string::npos) << r.output;
  EXPECT_EQ(fs::file_size(dir.file("exists.h5")), 8u);  // untouched
}

TEST(CollectCli, KilledRunLeavesNoIncompleteFileAndResumes) {
  TempDir dir;
  const std::string out = dir.file("k.h5");
  const int n = 6;
  // kill once the first episodes are written, well before the run can finish
  auto some_parts = [&] {
    int parts = 0;
    std::error_code ec;
    if (fs::exists(out + ".parts", ec))
      for (const auto& e : fs::directory_iterator(out + ".parts", ec)) parts += e.path().extension() == ".h5";
    return parts >= 1;
  };
  const auto k = ipress::testing::run_and_kill_when({"collect", "--episodes", std::to_string(n), "--seed", "9", "--threads",
                                                     "2", "--image-size", "48x64", "--out", out},
                                                    some_parts, 60);
  ASSERT_TRUE(k.killed) << "collect ended before it could be killed (status " << k.status << ")";
  EXPECT_FALSE(fs::exists(out)) << "a killed run must not leave a file at the final name";
  int complete = 0;
  for (const auto& e : fs::directory_iterator(out + ".parts")) {
    if (e.path().extension() != ".h5") continue;
    const std::string name = e.path().stem().string();
    ipress::data::h5::File f = ipress::data::h5::File::open(e.path().string());  // opens: complete
    EXPECT_TRUE(f.open_group(name).has_attr("num_samples"));
    ++complete;
  }
  EXPECT_GE(complete, 1);
  EXPECT_LT(complete, n);

  auto r = collect("--episodes 6 --seed 9 --threads 2 --out " + out);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--resume"), std::string::npos) << r.output;
  r = collect("--episodes 6 --seed 9 --threads 2 --resume --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("resumed"), std::string::npos) << r.output;
  validate_dataset(out);
  EXPECT_EQ(DatasetReader(out).episodes().size(), static_cast<size_t>(n));
  EXPECT_FALSE(fs::exists(out + ".parts"));
}
