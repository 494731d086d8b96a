// RealCell (real/real_cell.h) on real OS interfaces (tests/support/fake_real_cell.h: the loopback
// RTDE server, a pty firmware that closes the contact when the TCP is 2 mm into the cap, ALSA's
// file plugin, a video file): the expert presses the button through cell::run_episode, the
// streams have the dataset's lengths, and the safety rules act: workspace box, speed cap,
// overruns (hold and count, stop after K), a protective stop mid-episode, the config's checks.
#include "ipress/real/real_cell.h"

#include <gtest/gtest.h>

#include <thread>

#include <signal.h>

#include "ipress/base/error.h"
#include "ipress/base/interrupt.h"
#include "ipress/base/rng.h"
#include "ipress/cell/rollout.h"
#include "ipress/sim/expert.h"
#include "support/error_of.h"
#include "support/fake_real_cell.h"
#include "support/temp_dir.h"

using namespace ipress;
using namespace ipress::real;
using ipress::testing::error_of;
using ipress::testing::FakeRealCell;
using ipress::testing::TempDir;

namespace {

sim::ExpertConfig expert_for(const RealCellConfig& c) {
  sim::ExpertConfig e;
  e.start_half_xy_m = c.start_half_xy_m;
  e.start_min_height_m = c.start_min_height_m;
  e.start_max_height_m = c.start_max_height_m;
  e.retract_height_m = 0.01;
  e.rollout.retract_height_m = 0.005;
  e.hold_s = 0.3;
  e.rollout.time_limit_s = 15;
  return e;
}

struct Constant : cell::Policy {
  std::array<double, 3> a{};
  int sleep_ms = 0, sleep_at = -1, calls = 0, stop_after = 1000;
  std::array<double, 3> act(const cell::Observation&) override {
    if (sleep_at < 0 || calls == sleep_at) std::this_thread::sleep_for(std::chrono::milliseconds(sleep_ms));
    ++calls;
    return a;
  }
  bool finished() const override { return calls >= stop_after; }
};

}  // namespace

TEST(RealCell, TheExpertPressesTheButtonWithTheDatasetsStreams) {
  TempDir dir;
  FakeRealCell fake(dir.path.string());
  const RealCellConfig cfg = fake.config();
  RealCell cell(cfg);
  const sim::ExpertConfig expert = expert_for(cfg);
  Generator g = Generator::derive(7, 200);
  const auto start = sim::sample_start_pos(expert, cell.button_top_pos(), g);
  sim::ExpertPolicy policy(expert, cell.button_top_pos(), cell.control_rate_hz());
  const data::EpisodeRecord rec = cell::run_episode(cell, policy, start, 7, expert.rollout, "real");
  const int64_t T = static_cast<int64_t>(rec.actions.size());
  ASSERT_GT(T, 5);
  EXPECT_TRUE(rec.pressed);
  EXPECT_TRUE(rec.success) << "retracted " << rec.retracted << " stop " << rec.protective_stop;
  EXPECT_FALSE(rec.protective_stop);
  EXPECT_EQ(rec.mic_preroll_samples, 3 * 48000);
  EXPECT_EQ(static_cast<int64_t>(rec.mic.size()), rec.mic_preroll_samples + T * 4800);
  EXPECT_EQ(static_cast<int64_t>(rec.wrist_rgb.size()), T * 24 * 32 * 3);
  EXPECT_EQ(rec.image_height, 24);
  // the tone of the file came through (RMS of a 0.1-amplitude sine = 0.0707)
  double sum = 0;
  for (float v : rec.mic) sum += double(v) * v;
  EXPECT_NEAR(std::sqrt(sum / rec.mic.size()), 0.1 / std::sqrt(2.0), 0.002);
  // about 50 RTDE samples per 10-Hz tick (liveness, not timing: at least a third of them)
  EXPECT_GT(static_cast<int64_t>(rec.wrench.size()), T * 15);
  // the press force: 2000 N/m spring, contact at 2 mm -> peak between 4 N and the force limit
  EXPECT_GT(rec.peak_fz_n, 3.5);
  EXPECT_LT(rec.peak_fz_n, cfg.arm.force_limit_n);
  // the reported state holds after the press, the contact does not
  ASSERT_GE(rec.press_step, 0);
  EXPECT_EQ(rec.button_state.back(), 1);
  EXPECT_EQ(rec.button_contact.back(), 0);
  // every tick recorded (missed ticks, a matter of timing, are measured in bench/bm_real_cell)
  EXPECT_EQ(static_cast<int64_t>(cell.ticks().size()), T);
  // the server never saw a speed above the cap
  EXPECT_LE(fake.server().max_speed_seen(), cfg.max_speed_mps + 1e-9);
}

TEST(RealCell, TargetsStayInTheWorkspaceBoxAndSpeedIsCapped) {
  TempDir dir;
  FakeRealCell fake(dir.path.string());
  RealCellConfig cfg = fake.config();
  RealCell cell(cfg);
  Constant up;
  up.a = {0.0, 0.0, 0.02};  // 20 mm per tick upwards: 0.2 m/s asked, box top 50 mm above the cap
  up.stop_after = 12;
  cell::RolloutConfig rc;
  const data::EpisodeRecord rec = cell::run_episode(cell, up, {0.30, -0.20, FakeRealCell::kTopZ + 0.012}, 1, rc, "real");
  EXPECT_EQ(rec.actions.size(), 12u);
  EXPECT_GT(cell.stats().workspace_clips, 0);
  EXPECT_GT(cell.stats().speed_caps, 0);
  EXPECT_LE(fake.server().position()[2], cfg.workspace_max_m[2] + 0.0005);
  EXPECT_LE(fake.server().max_speed_seen(), cfg.max_speed_mps + 1e-9);
}

TEST(RealCell, ASlowPolicyIsHeldAndCountedThenStopped) {
  TempDir dir;
  FakeRealCell fake(dir.path.string());
  RealCellConfig cfg = fake.config();
  cfg.max_overruns = 3;
  RealCell cell(cfg);
  cell::RolloutConfig rc;
  // one slow act (150 ms: one tick missed), the rest in time: counted, the episode goes on
  Constant once;
  once.sleep_ms = 150;
  once.sleep_at = 2;
  once.stop_after = 5;
  const data::EpisodeRecord rec = cell::run_episode(cell, once, {0.30, -0.20, FakeRealCell::kTopZ + 0.012}, 1, rc, "real");
  EXPECT_EQ(rec.actions.size(), 5u);
  EXPECT_GE(cell.stats().overruns, 1);
  EXPECT_EQ(static_cast<int64_t>(rec.mic.size()), rec.mic_preroll_samples + 5 * 4800);
  // always 250 ms: two ticks missed each time -> the third consecutive miss stops the arm
  Constant slow;
  slow.sleep_ms = 250;
  const std::string e = error_of([&] { cell::run_episode(cell, slow, {0.30, -0.20, FakeRealCell::kTopZ + 0.012}, 2, rc, "real"); });
  EXPECT_NE(e.find("consecutive control ticks"), std::string::npos) << e;
  EXPECT_TRUE(cell.arm().stopped());
  for (int k = 0; k < 500 && fake.server().program_state() != 3; ++k) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  EXPECT_EQ(fake.server().program_state(), 3);  // the program was told to stop and end
}

TEST(RealCell, AProtectiveStopMidEpisodeEndsItAsAStop) {
  TempDir dir;
  FakeRealCell::Options o;
  o.server.protective_stop_at_package = 4500;  // ~9 s after streaming starts: during the episode
  FakeRealCell fake(dir.path.string(), o);
  RealCell cell(fake.config());
  Constant still;
  cell::RolloutConfig rc;
  rc.time_limit_s = 30;
  const data::EpisodeRecord rec = cell::run_episode(cell, still, {0.30, -0.20, FakeRealCell::kTopZ + 0.012}, 1, rc, "real");
  EXPECT_TRUE(rec.protective_stop);
  EXPECT_FALSE(rec.success);
  EXPECT_LT(rec.actions.size(), 300u);
}

// Ctrl-C mid-episode: the arm is stopped by the heartbeat thread, and the episode ends in
// Interrupted instead of being recorded as a finished one.
TEST(RealCell, CtrlCStopsTheArmAndDiscardsTheEpisode) {
  TempDir dir;
  FakeRealCell fake(dir.path.string());
  RealCell cell(fake.config());
  struct PressCtrlC : cell::Policy {
    int calls = 0;
    std::array<double, 3> act(const cell::Observation&) override {
      if (++calls == 3) request_stop(SIGINT);
      return {0, 0, -0.001};
    }
  } policy;
  cell::RolloutConfig rc;
  bool interrupted = false;
  try {
    cell::run_episode(cell, policy, {0.30, -0.20, FakeRealCell::kTopZ + 0.012}, 1, rc, "real");
  } catch (const Interrupted& e) {
    interrupted = std::string(e.what()).find("episode discarded") != std::string::npos;
  }
  clear_stop_request();
  EXPECT_TRUE(interrupted);
  EXPECT_TRUE(cell.arm().stopped());
  EXPECT_EQ(policy.calls, 3);
  for (int k = 0; k < 500 && fake.server().program_state() != 3; ++k) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  EXPECT_EQ(fake.server().program_state(), 3);
}

TEST(RealCell, ConfigsAreCheckedAndRoundTrip) {
  TempDir dir;
  FakeRealCell fake(dir.path.string());
  RealCellConfig c = fake.config();
  const RealCellConfig back = parse_real_cell_config(real_cell_config_json(c), "x.json");
  EXPECT_EQ(real_cell_config_json(back), real_cell_config_json(c));
  EXPECT_NO_THROW(validate_real_cell_config(c, "x.json"));
  RealCellConfig u = c;
  u.taught = false;
  EXPECT_NE(error_of([&] { validate_real_cell_config(u, "x.json"); }).find("cell-teach"), std::string::npos);
  u = c;
  u.start_max_height_m = 0.2;
  EXPECT_NE(error_of([&] { validate_real_cell_config(u, "x.json"); }).find("start box reaches outside"), std::string::npos);
  EXPECT_NE(error_of([&] { parse_real_cell_config("{\"arm\": {\"hots\": 1}}", "x.json"); }).find("x.json.arm: unknown key 'hots'"),
            std::string::npos);
  EXPECT_NE(error_of([&] { parse_real_cell_config("{\"max_speed_mps\": \"fast\"}", "x.json"); }).find("x.json.max_speed_mps"),
            std::string::npos);
  apply_cell_url("ur://192.168.1.20", c);
  EXPECT_EQ(c.arm.host, "192.168.1.20");
  apply_cell_url("ur://robot.lab:30104", c);
  EXPECT_EQ(c.arm.host, "robot.lab");
  EXPECT_EQ(c.arm.rtde_port, 30104);
  EXPECT_THROW(apply_cell_url("tcp://robot", c), Error);
  EXPECT_TRUE(is_real_cell_env(real_cell_env_json(c, "{}")));
  EXPECT_FALSE(is_real_cell_env("{\"cell\": {}}"));
}

TEST(RealCell, AMissingDeviceIsNamed) {
  TempDir dir;
  FakeRealCell fake(dir.path.string());
  RealCellConfig c = fake.config();
  c.camera.device = dir.file("no_such_video.avi");
  EXPECT_NE(error_of([&] { RealCell cell(c); }).find("no_such_video.avi: cannot open the camera"), std::string::npos);
  c = fake.config();
  c.arm.rtde_port = 1;
  EXPECT_NE(error_of([&] { RealCell cell(c); }).find("RTDE at 127.0.0.1:1: cannot connect"), std::string::npos);
}
