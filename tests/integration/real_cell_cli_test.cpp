// The real cell's commands end to end against the devices of tests/support/fake_real_cell.h (a
// loopback RTDE server, a pty firmware, ALSA's file plugin, a video file): cell-check prints what
// each device sees and fails naming a missing one; collect --cell writes a valid dataset whose env
// is the real cell's; evaluate --cell --expert writes rollouts that wasserstein-report matches with
// those demonstrations, while a simulated cell's rollouts are refused with a message saying so.
#include <gtest/gtest.h>

#include <fstream>

#include "ipress/data/dataset.h"
#include "ipress/real/real_cell.h"
#include "support/fake_real_cell.h"
#include "support/run_command.h"
#include "support/temp_dir.h"

using ipress::testing::FakeRealCell;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;
using ipress::testing::TempDir;

namespace {

std::string write_config(const TempDir& dir, const ipress::real::RealCellConfig& c) {
  const std::string path = dir.file("cell.json");
  std::ofstream(path) << ipress::real::real_cell_config_json(c);
  return path;
}

}  // namespace

TEST(RealCellCli, CellCheckPrintsEachDevice) {
  TempDir dir;
  FakeRealCell fake(dir.file("devices"));
  const std::string cfg = write_config(dir, fake.config());
  auto r = run_command(ipress_binary() + " cell-check --listen 0.5 --cell-config " + cfg);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("controller 5.11.1.108318, robot mode 7 (running), safety 1 (normal)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("64x48 at 30.0 fps reported"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("level -23.0 dBFS"), std::string::npos) << r.output;  // a 0.1-amplitude sine
  EXPECT_NE(r.output.find("'IPB1 fake-firmware', contact 0, reported 0"), std::string::npos) << r.output;
  EXPECT_TRUE(fake.server().program().empty());  // nothing was sent to move the arm
  // a missing device: that line fails, the others are still checked, exit 1
  ipress::real::RealCellConfig c = fake.config();
  c.button.device = dir.file("ttyACM9");
  r = run_command(ipress_binary() + " cell-check --listen 0.2 --cell-config " + write_config(dir, c));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("button  FAILED: " + dir.file("ttyACM9") + ": cannot open"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("mic     ipress_fake_mic"), std::string::npos) << r.output;
}

TEST(RealCellCli, CollectAndEvaluateOnTheRealCell) {
  TempDir dir;
  FakeRealCell fake(dir.file("devices"));
  const std::string cfg = write_config(dir, fake.config());
  const std::string url = " --cell ur://127.0.0.1:" + std::to_string(fake.server().rtde_port()) + " --cell-config " + cfg;
  auto r = run_command(ipress_binary() + " collect --episodes 2 --image-size 24x32 --seed 5 --out " + dir.file("demos.h5") + url);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ASSERT_NO_THROW(ipress::data::validate_dataset(dir.file("demos.h5")));
  {
    ipress::data::DatasetReader demos(dir.file("demos.h5"));
    EXPECT_EQ(demos.episodes().size(), 2u);
    EXPECT_TRUE(ipress::real::is_real_cell_env(demos.info().env_json));
    EXPECT_EQ(demos.info().env_json.find("\"cell\""), std::string::npos);  // nothing to rebuild a simulator from
  }
  EXPECT_NE(r.output.find("2/2 successful"), std::string::npos) << r.output;

  r = run_command(ipress_binary() + " evaluate --expert --rollouts 1 --image-size 24x32 --out " + dir.file("eval_real.h5") + url);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_command(ipress_binary() + " wasserstein-report --expert " + dir.file("demos.h5") + " --eval " +
                  dir.file("eval_real.h5") + " --out " + dir.file("report"));
  EXPECT_EQ(r.exit_code, 0) << r.output;

  // rollouts of the simulated cell against real demonstrations: refused, saying why
  r = run_command(ipress_binary() + " evaluate --expert --rollouts 1 --image-size 24x32 --out " + dir.file("eval_sim.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_command(ipress_binary() + " wasserstein-report --expert " + dir.file("demos.h5") + " --eval " +
                  dir.file("eval_sim.h5") + " --out " + dir.file("report2"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("made in the simulated cell, but the expert dataset"), std::string::npos) << r.output;
}

TEST(RealCellCli, CellTeachRecordsTheButtonPoseWithoutMovingTheArm) {
  TempDir dir;
  FakeRealCell fake(dir.file("devices"));
  ipress::real::RealCellConfig c = fake.config();
  c.taught = false;
  const std::string cfg = write_config(dir, c);
  const std::string out = dir.file("taught.json");
  auto r = run_command("echo | " + ipress_binary() + " cell-teach --cell-config " + cfg + " --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("rest the fingertip on the centre of the button's cap"), std::string::npos) << r.output;
  const ipress::real::RealCellConfig t = ipress::real::load_real_cell_config(out);
  EXPECT_TRUE(t.taught);
  const std::array<double, 3> p = fake.server().position();  // where the operator left the TCP
  for (int i = 0; i < 3; ++i) EXPECT_EQ(t.button_top_m[i], p[i]);
  EXPECT_NEAR(t.workspace_min_m[2], p[2] - 0.01, 1e-12);
  EXPECT_NEAR(t.workspace_max_m[0], p[0] + c.start_half_xy_m + 0.03, 1e-12);
  EXPECT_NO_THROW(ipress::real::validate_real_cell_config(t, out));
  EXPECT_TRUE(fake.server().program().empty());
  // an existing output is kept without --overwrite
  r = run_command("echo | " + ipress_binary() + " cell-teach --cell-config " + cfg + " --out " + out);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("exists (pass --overwrite"), std::string::npos) << r.output;
}

TEST(RealCellCli, BadCellArgumentsAreClearErrors) {
  TempDir dir;
  auto r = run_command(ipress_binary() + " collect --episodes 1 --out " + dir.file("d.h5") + " --cell ur://localhost");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("--cell needs --cell-config FILE"), std::string::npos) << r.output;
  std::ofstream(dir.file("bad.json")) << "{\"arm\": {\"host\": 5}}";
  r = run_command(ipress_binary() + " collect --episodes 1 --out " + dir.file("d.h5") + " --cell ur://localhost --cell-config " +
                  dir.file("bad.json"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find(dir.file("bad.json") + ".arm.host: expected a string"), std::string::npos) << r.output;
  std::ofstream(dir.file("untaught.json")) << "{}";
  r = run_command(ipress_binary() + " evaluate --expert --out " + dir.file("e.h5") + " --cell ur://localhost --cell-config " +
                  dir.file("untaught.json"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("not taught"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir.file("d.h5")));
  EXPECT_FALSE(std::filesystem::exists(dir.file("e.h5")));
}
