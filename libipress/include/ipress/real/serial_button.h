#pragma once
// The instrumented button's microcontroller over a serial port (docs/button_serial_protocol.md):
// ASCII lines "S <t_us> <contact>*CS" (status, every 10 ms), "E <t_us> <contact>*CS" (an edge, at
// once), "H <text>*CS" (hello), where t_us is the MCU's microsecond clock (uint32, wrapping) and
// CS two hex digits, the XOR of every byte before '*'. The host maps MCU time to its steady clock
// (the smallest host-minus-MCU offset seen: the line with the least transmission delay) and applies
// the same report-and-hold rule as the simulated cell: the reported state is 1 while the contact
// is closed and for hold_s after it last was (sim/cell_config.h button_report_hold_s).
#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace ipress::real {

/// One parsed line. kind: 'S' status, 'E' edge, 'H' hello.
struct ButtonLine {
  char kind = 0;
  uint32_t mcu_us = 0;
  int contact = 0;
  std::string text;  // hello text
};

/// XOR of the bytes (the line's checksum).
uint8_t button_checksum(const std::string& body);
/// Parses one line without its newline (a trailing '\r' is ignored). nullopt with `why` set for
/// a malformed line or a checksum mismatch.
std::optional<ButtonLine> parse_button_line(const std::string& line, std::string& why);
/// The line as the firmware sends it, with checksum and "\n" (tests, docs).
std::string format_button_line(const ButtonLine& line);

/// Contact edges on the host clock (seconds) and the report-and-hold rule over them.
class ButtonTimeline {
 public:
  /// Adds the contact state from time t_s on (edges must come in time order; equal states merge).
  void add(double t_s, int contact);
  int contact_at(double t_s) const;
  /// 1 if the contact is closed at t_s or was closed at some time in (t_s - hold_s, t_s].
  int reported_at(double t_s, double hold_s) const;
  /// Forgets edges before t_s - keep_s (keeps the state at that time).
  void trim(double t_s, double keep_s);
  size_t edges() const { return edges_.size(); }

 private:
  std::vector<std::pair<double, int>> edges_;  // (time, state from then on)
};

struct SerialButtonConfig {
  std::string device = "/dev/ttyACM0";
  int baud = 115200;
  double hold_s = 3.0;       // report-and-hold (sim: button_report_hold_s)
  double timeout_s = 1.0;    // open: a first valid line within it; running: silence longer is an error
};

struct ButtonStats {
  int64_t lines = 0, bad_lines = 0, edges = 0;
  std::string hello;          // the last hello text
  std::string last_bad;       // why the last bad line was rejected
};

class SerialButton {
 public:
  /// Opens the device (raw 8N1 at baud), asks for a hello and waits for a first valid line.
  /// ipress::Error naming the device: missing, not a tty, unsupported baud, or silent.
  explicit SerialButton(const SerialButtonConfig& config);
  ~SerialButton();
  SerialButton(const SerialButton&) = delete;
  SerialButton& operator=(const SerialButton&) = delete;

  /// Seconds on the host steady clock (the same clock as the other devices' timestamps).
  static double now_s();
  /// The raw contact and the reported state at host time t_s (<= now).
  int contact_at(double t_s) const;
  int reported_at(double t_s) const;
  /// Host time of the newest valid line; < 0 before any.
  double last_line_s() const;
  /// False once the device went away or stayed silent for timeout_s; error() says which.
  bool ok() const;
  std::string error() const;
  ButtonStats stats() const;
  /// Host-minus-MCU clock offset in use [s].
  double clock_offset_s() const;

 private:
  void reader_loop();
  void handle(const std::string& line, double received_s);

  SerialButtonConfig cfg_;
  int fd_ = -1;
  mutable std::mutex mutex_;
  ButtonTimeline timeline_;
  ButtonStats stats_;
  std::string error_;
  double offset_s_ = 0;
  bool have_offset_ = false;
  uint64_t mcu_high_ = 0;   // wrap count << 32
  uint32_t mcu_last_ = 0;
  double last_line_s_ = -1;
  std::atomic<bool> quit_{false};
  std::thread reader_;
};

}  // namespace ipress::real
