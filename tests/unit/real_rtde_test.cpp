// The RTDE client and the UR arm against an RTDE server written in the tests from UR's guide
// (tests/support/rtde_test_server.h), on loopback: the wire format against hand-written bytes,
// the handshake, version negotiation, recipes (and a missing variable), streaming, a dropped
// connection, a protective stop mid-run, late packages, the program upload, the watchdog when the
// client process dies, the client-side force limit and the stop on Ctrl-C.
#include "ipress/real/rtde.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <thread>

#include "ipress/base/error.h"
#include "ipress/base/interrupt.h"
#include "ipress/real/ur_arm.h"
#include "ipress/real/urscript.h"
#include "support/error_of.h"
#include "support/rtde_test_server.h"

using namespace ipress;
using namespace ipress::real;
using ipress::testing::error_of;
using ipress::testing::RtdeTestServer;

namespace {

// Polls cond every 2 ms for up to timeout_s (a liveness bound, not a timing claim).
template <class F>
bool eventually(F cond, double timeout_s = 3.0) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                          std::chrono::duration<double>(timeout_s));
  while (std::chrono::steady_clock::now() < end) {
    if (cond()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return cond();
}

UrArmConfig arm_config(const RtdeTestServer& s) {
  UrArmConfig c;
  c.host = "127.0.0.1";
  c.rtde_port = s.rtde_port();
  c.script_port = s.script_port();
  c.timeout_s = 1.0;
  return c;
}

}  // namespace

TEST(RealRtde, PackagesAreBigEndianWithSizeIncludingTheHeader) {
  rtde::Writer w;
  w.u16(2);
  const std::vector<uint8_t> pkg = rtde::encode_package(rtde::PackageType::RequestProtocolVersion, w.bytes());
  EXPECT_EQ(pkg, (std::vector<uint8_t>{0x00, 0x05, 'V', 0x00, 0x02}));

  rtde::Writer d;
  d.f64(1.0);
  d.i32(-2);
  EXPECT_EQ(d.bytes(), (std::vector<uint8_t>{0x3f, 0xf0, 0, 0, 0, 0, 0, 0, 0xff, 0xff, 0xff, 0xfe}));

  rtde::Recipe r;
  r.id = 7;
  r.names = {"a", "b", "c"};
  r.types = {rtde::FieldType::Int32, rtde::FieldType::Vector3d, rtde::FieldType::Uint8};
  std::vector<rtde::FieldValue> v(3);
  v[0].v[0] = -5;
  v[1].n = 3;
  v[1].v = {0.5, -1.25, 2.0};
  v[2].v[0] = 200;
  const std::vector<uint8_t> bytes = rtde::encode_data(r, v);
  ASSERT_EQ(bytes.size(), 1u + 4 + 24 + 1);
  EXPECT_EQ(bytes[0], 7);
  EXPECT_EQ(bytes[4], 0xfb);      // -5 low byte
  EXPECT_EQ(bytes[5], 0x3f);      // 0.5 = 0x3FE0...
  EXPECT_EQ(bytes[6], 0xe0);
  EXPECT_EQ(bytes.back(), 200);
  const std::vector<uint8_t> payload(bytes.begin() + 1, bytes.end());
  rtde::Reader rd(payload, "test");
  const std::vector<rtde::FieldValue> back = rtde::decode_data(r, rd);
  EXPECT_EQ(back[0].scalar(), -5);
  EXPECT_EQ(back[1].v[1], -1.25);
  EXPECT_EQ(back[2].scalar(), 200);
  // a package of the wrong size for the recipe
  const std::vector<uint8_t> short_payload(payload.begin(), payload.end() - 1);
  rtde::Reader rs(short_payload, "test");
  EXPECT_THROW(rtde::decode_data(r, rs), Error);
  v[1].n = 1;
  EXPECT_THROW(rtde::encode_data(r, v), Error);
}

TEST(RealRtde, HandshakeNegotiatesVersionTwoAndReadsTheControllerVersion) {
  RtdeTestServer server;
  rtde::ClientOptions o;
  o.port = server.rtde_port();
  rtde::Client c(o);
  EXPECT_EQ(c.controller_version().text(), "5.11.1.108318");
  const rtde::Recipe& out = c.setup_outputs({"timestamp", "actual_TCP_pose", "robot_mode"}, 500);
  ASSERT_EQ(out.types.size(), 3u);
  EXPECT_EQ(out.types[1], rtde::FieldType::Vector6d);
  EXPECT_EQ(out.payload_bytes(), 8u + 48 + 4);
  const rtde::Recipe& in = c.setup_inputs({"input_int_register_24", "input_double_register_24"});
  EXPECT_EQ(in.id, 2);
  std::atomic<int> n{0};
  std::atomic<double> last_t{-1};
  c.start([&](std::chrono::steady_clock::time_point, const std::vector<rtde::FieldValue>& v) {
    ASSERT_EQ(v.size(), 3u);
    EXPECT_GT(v[0].scalar(), last_t.load());  // controller time increases
    last_t = v[0].scalar();
    EXPECT_EQ(v[2].scalar(), 7);
    ++n;
  });
  EXPECT_TRUE(eventually([&] { return n.load() >= 50; }));
  EXPECT_EQ(server.output_frequency(), 500);
  EXPECT_TRUE(c.send_message("hello from the test", "ipress"));
  EXPECT_TRUE(c.pause());
  EXPECT_TRUE(eventually([&] { return server.messages().size() == 1; }));
  EXPECT_EQ(server.messages()[0], "hello from the test");
  const std::vector<char> types = server.package_types();
  const std::vector<char> expect = {'V', 'v', 'O', 'I', 'S', 'M', 'P'};
  EXPECT_EQ(types, expect);
}

TEST(RealRtde, AControllerWithoutVersionTwoIsRefusedWithAMessage) {
  RtdeTestServer::Options so;
  so.accepted_versions = {1};
  RtdeTestServer server(so);
  rtde::ClientOptions o;
  o.port = server.rtde_port();
  const std::string e = error_of([&] { rtde::Client c(o); });
  EXPECT_NE(e.find("does not accept RTDE protocol version 2"), std::string::npos) << e;
  EXPECT_NE(e.find(":" + std::to_string(server.rtde_port())), std::string::npos) << e;
}

TEST(RealRtde, NothingListeningIsAClearError) {
  int port;
  {
    RtdeTestServer server;
    port = server.rtde_port();
  }
  rtde::ClientOptions o;
  o.port = port;
  const std::string e = error_of([&] { rtde::Client c(o); });
  EXPECT_NE(e.find("cannot connect"), std::string::npos) << e;
}

TEST(RealRtde, AVariableTheControllerLacksIsNamedOrReplacedByItsFallback) {
  RtdeTestServer::Options so;
  so.offer_safety_status = false;
  RtdeTestServer server(so);
  rtde::ClientOptions o;
  o.port = server.rtde_port();
  {
    rtde::Client c(o);
    const std::string e = error_of([&] { c.setup_outputs({"timestamp", "no_such_variable"}, 125); });
    EXPECT_NE(e.find("no_such_variable (NOT_FOUND)"), std::string::npos) << e;
    const rtde::Recipe& r = c.setup_outputs_with_fallback({"timestamp", "safety_status"}, 125, {{"safety_status", "safety_mode"}});
    EXPECT_EQ(r.names[1], "safety_mode");
    EXPECT_NE(error_of([&] { c.setup_outputs({"timestamp"}, 1000); }).find("(0, 500]"), std::string::npos);
  }
}

TEST(RealUrArm, SendsItsProgramFollowsTheHeartbeatAndMovesOnCommand) {
  RtdeTestServer server;
  UrArm arm(arm_config(server));
  ASSERT_TRUE(arm.wait_for_program(2.0));
  EXPECT_EQ(server.program(), urscript_program(arm.config().script));
  EXPECT_EQ(arm.output_names()[4], "safety_status");
  const std::array<double, 3> p0 = server.position();
  arm.command_speed({0.0, 0.0, -0.02}, 0.1);  // 2 mm down over one tick, then hold
  EXPECT_TRUE(eventually([&] { return server.position()[2] < p0[2] - 0.0015; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  const double z = server.position()[2];
  EXPECT_NEAR(z, p0[2] - 0.002, 0.0006);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(server.position()[2], z);  // held after the command's duration
  EXPECT_TRUE(eventually([&] { return std::abs(arm.latest().tcp_pose[2] - z) < 1e-12; }));
  EXPECT_EQ(server.program_state(), 1);  // the heartbeat keeps the program alive
  const ArmLinkStats st = arm.stats();
  EXPECT_GT(st.packages, 50);
  EXPECT_GT(st.heartbeats, 10);
  EXPECT_FALSE(st.safety_stop_seen);
}

TEST(RealUrArm, TheProgramReadsAndWritesTheRegistersTheClientUses) {
  UrScriptConfig c;
  c.register_base = 30;
  c.stale_cycles = 77;
  const std::string p = urscript_program(c);
  for (const char* s : {"read_input_integer_register(30)", "read_input_integer_register(31)",
                        "read_input_integer_register(32)", "read_input_float_register(30)",
                        "read_input_float_register(33)", "write_output_integer_register(30, last_beat)",
                        "if stale > 77:", "stopl(", "halt", "speedl([0, 0, 0, 0, 0, 0]"})
    EXPECT_NE(p.find(s), std::string::npos) << s;
  c.register_base = 45;
  EXPECT_THROW(urscript_program(c), Error);
}

TEST(RealUrArm, ADroppedConnectionIsReported) {
  RtdeTestServer::Options so;
  so.drop_after_packages = 100;
  RtdeTestServer server(so);
  UrArm arm(arm_config(server));
  EXPECT_TRUE(eventually([&] { return !arm.link_ok(); }));
  EXPECT_NE(arm.link_error().find("closed the connection"), std::string::npos) << arm.link_error();
}

TEST(RealUrArm, AProtectiveStopMidRunIsSeenInTheSamples) {
  RtdeTestServer::Options so;
  so.protective_stop_at_package = 150;
  RtdeTestServer server(so);
  UrArm arm(arm_config(server));
  ASSERT_TRUE(arm.wait_for_data(2.0));
  EXPECT_FALSE(arm.latest().safety_stopped());
  EXPECT_TRUE(eventually([&] { return arm.latest().safety_stopped(); }));
  EXPECT_EQ(arm.latest().safety, 3);
  EXPECT_TRUE(arm.stats().safety_stop_seen);
}

TEST(RealUrArm, LatePackagesAreCounted) {
  RtdeTestServer::Options so;
  so.late_every = 40;
  so.late_ms = 30;
  RtdeTestServer server(so);
  UrArm arm(arm_config(server));
  // (a loaded machine adds late packages of its own; the deliberate 30-ms pauses must be among them)
  EXPECT_TRUE(eventually([&] { return arm.stats().late_packages >= 2 && arm.stats().max_gap_s >= 0.025; }));
}

TEST(RealUrArm, ClientSideForceLimitStopsTheArm) {
  RtdeTestServer server;
  UrArmConfig c = arm_config(server);
  c.force_limit_n = 10;  // 5000 N/m spring: 2 mm deep
  UrArm arm(c);
  ASSERT_TRUE(arm.wait_for_program(2.0));
  const double z0 = server.position()[2];
  server.set_surface(z0 - 0.001);
  arm.command_speed({0, 0, -0.05}, 0.5);  // would go 25 mm deep
  EXPECT_TRUE(eventually([&] { return arm.stopped(); }));
  EXPECT_TRUE(arm.stats().force_limit_tripped);
  EXPECT_NE(arm.stop_reason().find("force limit"), std::string::npos);
  EXPECT_TRUE(eventually([&] { return server.program_state() == 3; }));
  // stopped soon after crossing 10 N (3 mm below z0; at 50 mm/s each 20 ms of delay is 1 mm), far
  // from the 25 mm it was sent
  EXPECT_LT(server.position()[2], z0 - 0.0029);
  EXPECT_GT(server.position()[2], z0 - 0.010);
}

TEST(RealUrArm, StopRequestStopsTheArmBeforeTheStageSeesIt) {
  RtdeTestServer server;
  UrArm arm(arm_config(server));
  ASSERT_TRUE(arm.wait_for_program(2.0));
  arm.command_speed({0.01, 0, 0}, 5.0);
  request_stop(SIGINT);
  EXPECT_TRUE(eventually([&] { return arm.stopped(); }, 1.0));
  clear_stop_request();
  EXPECT_TRUE(arm.stats().stop_requested_tripped);
  EXPECT_TRUE(eventually([&] { return server.program_state() == 3; }));
}

// A client killed mid-motion (no destructor, no stop command): the program's watchdog stops the
// arm once the heartbeat has not changed for ~2 ticks.
TEST(RealUrArm, AKilledClientLeavesTheArmStoppedByTheWatchdog) {
  RtdeTestServer server;
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    try {
      UrArm arm(arm_config(server));
      if (!arm.wait_for_program(2.0)) _exit(3);
      arm.command_speed({0.0, 0.0, 0.01}, 10.0);  // 10 s of motion
      std::this_thread::sleep_for(std::chrono::seconds(10));  // killed long before
    } catch (...) {
      _exit(4);
    }
    _exit(0);
  }
  ASSERT_TRUE(eventually([&] { return server.position()[2] > RtdeTestServer::Options().start_pos[2] + 0.0005; }));
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFSIGNALED(status));
  const double z_kill = server.position()[2];
  ASSERT_TRUE(eventually([&] { return server.program_state() == 2; }));
  EXPECT_GT(server.watchdog_stop_time(), server.last_heartbeat_time());
  const double z = server.position()[2];
  EXPECT_LT(z - z_kill, 0.01 * 0.3);  // moved for at most the 0.2-s stale window (and a read's lag) after the kill
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(server.position()[2], z);
}
