// The instrumented button's serial line protocol (docs/button_serial_protocol.md): the line format
// against checksums computed by hand (python: functools.reduce(xor, map(ord, body))), the
// report-and-hold rule against a 1-kHz sampled pulse stretcher (the simulated microcontroller's
// rule), and the whole reader over a real pseudo-terminal pair, the test playing the firmware.
#include "ipress/real/serial_button.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <stdlib.h>
#include <unistd.h>

#include <cmath>
#include <thread>

#include "ipress/base/error.h"
#include "support/error_of.h"

using namespace ipress;
using namespace ipress::real;
using ipress::testing::error_of;

namespace {

// The firmware's side of a pseudo-terminal; the reader opens slave_path().
struct FakeFirmware {
  int master = -1;
  std::string slave;
  FakeFirmware() {
    master = posix_openpt(O_RDWR | O_NOCTTY);
    EXPECT_GE(master, 0);
    grantpt(master);
    unlockpt(master);
    slave = ptsname(master);
  }
  ~FakeFirmware() { ::close(master); }
  void send(const std::string& s) const { ASSERT_EQ(::write(master, s.data(), s.size()), static_cast<ssize_t>(s.size())); }
  void line(char kind, uint32_t t_us, int contact) const {
    ButtonLine l;
    l.kind = kind;
    l.mcu_us = t_us;
    l.contact = contact;
    send(format_button_line(l));
  }
  std::string read_some() const {
    pollfd p{master, POLLIN, 0};
    if (poll(&p, 1, 1000) <= 0) return "";
    char b[64];
    const ssize_t n = ::read(master, b, sizeof b);
    return n > 0 ? std::string(b, static_cast<size_t>(n)) : "";
  }
};

template <class F>
bool eventually(F cond, double timeout_s = 2.0) {
  const double end = SerialButton::now_s() + timeout_s;
  while (SerialButton::now_s() < end) {
    if (cond()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return cond();
}

}  // namespace

TEST(RealSerialButton, LinesCarryAnXorChecksum) {
  ButtonLine s;
  s.kind = 'S';
  s.mcu_us = 1000;
  s.contact = 1;
  EXPECT_EQ(format_button_line(s), "S 1000 1*63\n");
  ButtonLine e;
  e.kind = 'E';
  e.mcu_us = 4294967295u;
  e.contact = 0;
  EXPECT_EQ(format_button_line(e), "E 4294967295 0*78\n");

  std::string why;
  auto h = parse_button_line("H IPB1 fw 0.3*3E\r", why);
  ASSERT_TRUE(h) << why;
  EXPECT_EQ(h->kind, 'H');
  EXPECT_EQ(h->text, "IPB1 fw 0.3");
  auto p = parse_button_line("S 1000 1*63", why);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->mcu_us, 1000u);
  EXPECT_EQ(p->contact, 1);
  EXPECT_FALSE(parse_button_line("S 1000 0*63", why));
  EXPECT_EQ(why, "checksum mismatch");
  EXPECT_FALSE(parse_button_line("S 1000 1", why));
  EXPECT_FALSE(parse_button_line("S 1000 2*60", why));  // 2 is no contact state (checksum right)
  EXPECT_EQ(why, "expected '<kind> <t_us> <0|1>'");
  EXPECT_FALSE(parse_button_line("X 1 1*09", why));
}

// The sim's microcontroller rule, sampled at 1 kHz: reported = closed now, or closed at a sample
// less than hold_s ago.
TEST(RealSerialButton, ReportAndHoldMatchesASampledPulseStretcher) {
  const std::vector<std::pair<double, double>> closures = {{1.000, 1.080}, {1.500, 1.503}, {6.2, 6.9}};
  auto closed = [&](double t) {
    for (auto [a, b] : closures)
      if (t >= a && t < b) return 1;
    return 0;
  };
  ButtonTimeline tl;
  tl.add(0.0, 0);
  for (auto [a, b] : closures) {
    tl.add(a, 1);
    tl.add(b, 0);
  }
  const double hold = 3.0;
  double last_closed = -1e9;
  int mismatches = 0;
  for (int k = 0; k < 12000; ++k) {
    const double t = k * 0.001 + 0.0005;  // between 1-kHz edges
    if (closed(t)) last_closed = t;
    const int ref = closed(t) || (t - last_closed) < hold ? 1 : 0;
    // the sampled rule ends its hold up to one sample (1 ms) before the continuous one
    bool at_hold_end = false;
    for (auto [a, b] : closures) at_hold_end = at_hold_end || std::abs(t - (b + hold)) < 0.0011;
    if (!at_hold_end && tl.reported_at(t, hold) != ref) ++mismatches;
    if (tl.contact_at(t) != closed(t)) ++mismatches;
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_EQ(tl.reported_at(4.502, hold), 1);
  EXPECT_EQ(tl.reported_at(4.504, hold), 0);
  EXPECT_EQ(tl.reported_at(1.2, 0.0), 0);  // hold 0 = the raw contact
}

TEST(RealSerialButton, ReadsStatusAndEdgesOverAPseudoTerminal) {
  FakeFirmware fw;
  SerialButtonConfig c;
  c.device = fw.slave;
  c.hold_s = 0.5;
  std::thread firmware([&] {
    // answers the host's hello request, then reports
    EXPECT_EQ(fw.read_some(), "?\n");
    ButtonLine h;
    h.kind = 'H';
    h.text = "IPB1 test-firmware";
    fw.send(format_button_line(h));
    fw.line('S', 4294000000u, 0);  // the MCU clock wraps in the middle of the test
  });
  SerialButton b(c);
  firmware.join();
  EXPECT_TRUE(eventually([&] { return b.stats().hello == "IPB1 test-firmware"; }));
  const double t_press = SerialButton::now_s();
  fw.line('E', 4294900000u, 1);  // +0.9 s on the MCU clock
  fw.send("S 1 1*00\n");         // a corrupted line
  EXPECT_TRUE(eventually([&] { return b.contact_at(SerialButton::now_s()) == 1; }));
  fw.line('E', 32704u, 0);       // wrapped: +0.1 s after the press
  EXPECT_TRUE(eventually([&] { return b.stats().edges == 2; }));
  const double now = SerialButton::now_s();
  EXPECT_EQ(b.contact_at(now), 0);
  EXPECT_EQ(b.reported_at(now), 1);  // within the 0.5-s hold
  EXPECT_EQ(b.reported_at(now + 0.7), 0);
  const ButtonStats st = b.stats();
  EXPECT_EQ(st.bad_lines, 1);
  EXPECT_NE(st.last_bad.find("checksum mismatch"), std::string::npos);
  // MCU time maps onto the host clock by the smallest host-minus-MCU offset: the release (MCU
  // 4295.000000 s after unwrapping) lands between the test's press and now.
  EXPECT_GE(b.clock_offset_s() + 4295.0, t_press);
  EXPECT_LE(b.clock_offset_s() + 4295.0, now);
  EXPECT_TRUE(b.ok());
}

TEST(RealSerialButton, SilentOrMissingDevicesAreClearErrors) {
  SerialButtonConfig c;
  c.device = "/nonexistent/ttyACM7";
  std::string e = error_of([&] { SerialButton b(c); });
  EXPECT_NE(e.find("/nonexistent/ttyACM7: cannot open"), std::string::npos) << e;
  c.device = "/dev/null";
  e = error_of([&] { SerialButton b(c); });
  EXPECT_NE(e.find("/dev/null: not a serial port"), std::string::npos) << e;
  FakeFirmware fw;
  c.device = fw.slave;
  c.timeout_s = 0.2;
  e = error_of([&] { SerialButton b(c); });
  EXPECT_NE(e.find(fw.slave + ": no valid line from the button"), std::string::npos) << e;
  EXPECT_NE(e.find("silent"), std::string::npos) << e;
  c.baud = 12345;
  e = error_of([&] { SerialButton b(c); });
  EXPECT_NE(e.find("unsupported baud rate 12345"), std::string::npos) << e;
}

TEST(RealSerialButton, ASilenceWhileRunningIsReported) {
  FakeFirmware fw;
  SerialButtonConfig c;
  c.device = fw.slave;
  c.timeout_s = 0.15;
  std::thread firmware([&] {
    EXPECT_EQ(fw.read_some(), "?\n");
    fw.line('S', 10, 0);  // and then nothing
  });
  SerialButton b(c);
  firmware.join();
  EXPECT_TRUE(eventually([&] { return !b.ok(); }));
  EXPECT_NE(b.error().find("sent nothing"), std::string::npos) << b.error();
}
