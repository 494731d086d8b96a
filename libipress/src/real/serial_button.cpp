#include "ipress/real/serial_button.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "ipress/base/error.h"

namespace ipress::real {
namespace {

speed_t baud_constant(int baud) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 921600: return B921600;
    default: return 0;
  }
}

}  // namespace

uint8_t button_checksum(const std::string& body) {
  uint8_t x = 0;
  for (char c : body) x ^= static_cast<uint8_t>(c);
  return x;
}

std::optional<ButtonLine> parse_button_line(const std::string& raw, std::string& why) {
  std::string line = raw;
  if (!line.empty() && line.back() == '\r') line.pop_back();
  const size_t star = line.rfind('*');
  if (star == std::string::npos || star + 3 != line.size()) {
    why = "no *checksum at the end";
    return std::nullopt;
  }
  const std::string body = line.substr(0, star);
  char* end = nullptr;
  const std::string cs_text = line.substr(star + 1);
  const long cs = std::strtol(cs_text.c_str(), &end, 16);
  if (end != cs_text.c_str() + 2) {
    why = "checksum is not two hex digits";
    return std::nullopt;
  }
  if (static_cast<uint8_t>(cs) != button_checksum(body)) {
    why = "checksum mismatch";
    return std::nullopt;
  }
  if (body.size() < 2 || body[1] != ' ') {
    why = "no line kind";
    return std::nullopt;
  }
  ButtonLine out;
  out.kind = body[0];
  if (out.kind == 'H') {
    out.text = body.substr(2);
    return out;
  }
  if (out.kind != 'S' && out.kind != 'E') {
    why = std::string("unknown line kind '") + out.kind + "'";
    return std::nullopt;
  }
  unsigned long long t = 0;
  int contact = -1;
  char extra = 0;
  if (std::sscanf(body.c_str() + 2, "%llu %d %c", &t, &contact, &extra) != 2 || t > 0xffffffffull ||
      (contact != 0 && contact != 1)) {
    why = "expected '<kind> <t_us> <0|1>'";
    return std::nullopt;
  }
  out.mcu_us = static_cast<uint32_t>(t);
  out.contact = contact;
  return out;
}

std::string format_button_line(const ButtonLine& l) {
  std::string body = std::string(1, l.kind) + " ";
  body += l.kind == 'H' ? l.text : std::to_string(l.mcu_us) + " " + std::to_string(l.contact);
  char cs[8];
  std::snprintf(cs, sizeof cs, "*%02X\n", button_checksum(body));
  return body + cs;
}

void ButtonTimeline::add(double t, int contact) {
  if (!edges_.empty()) {
    if (edges_.back().second == contact) return;
    if (t < edges_.back().first) t = edges_.back().first;
  }
  edges_.emplace_back(t, contact);
}

int ButtonTimeline::contact_at(double t) const {
  int state = 0;
  for (const auto& [te, s] : edges_) {
    if (te > t) break;
    state = s;
  }
  return state;
}

int ButtonTimeline::reported_at(double t, double hold_s) const {
  if (contact_at(t)) return 1;
  // the contact is open at t: when did it last open (the end of its last closure before t)?
  double opened = -1e300;
  bool was_closed = false;
  for (const auto& [te, s] : edges_) {
    if (te > t) break;
    if (s == 0 && was_closed) opened = te;
    was_closed = s == 1;
  }
  return t - opened < hold_s ? 1 : 0;
}

void ButtonTimeline::trim(double t, double keep_s) {
  const double cut = t - keep_s;
  size_t first = 0;
  while (first + 2 < edges_.size() && edges_[first + 1].first < cut) ++first;
  edges_.erase(edges_.begin(), edges_.begin() + static_cast<std::ptrdiff_t>(first));
}

double SerialButton::now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

SerialButton::SerialButton(const SerialButtonConfig& config) : cfg_(config) {
  const std::string& dev = cfg_.device;
  const speed_t speed = baud_constant(cfg_.baud);
  if (speed == 0) throw Error(dev + ": unsupported baud rate " + std::to_string(cfg_.baud));
  if (!(cfg_.hold_s >= 0)) throw Error(dev + ": hold_s must be >= 0");
  fd_ = ::open(dev.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC | O_NONBLOCK);
  if (fd_ < 0) throw Error(dev + ": cannot open the button's serial port (" + std::strerror(errno) + ")");
  termios tio{};
  if (tcgetattr(fd_, &tio) != 0) {
    ::close(fd_);
    throw Error(dev + ": not a serial port (" + std::strerror(errno) + ")");
  }
  cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cflag &= ~(CSTOPB | PARENB);
  cfsetispeed(&tio, speed);
  cfsetospeed(&tio, speed);
  tcsetattr(fd_, TCSANOW, &tio);
  tcflush(fd_, TCIFLUSH);
  const char hello[] = "?\n";
  if (::write(fd_, hello, 2) != 2) {
    ::close(fd_);
    throw Error(dev + ": cannot write to the button's serial port (" + std::strerror(errno) + ")");
  }
  reader_ = std::thread([this] { reader_loop(); });
  const double deadline = now_s() + cfg_.timeout_s;
  while (now_s() < deadline && last_line_s() < 0 && ok())
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  if (last_line_s() < 0) {
    const ButtonStats st = stats();
    const std::string why = !ok() ? error()
                            : st.bad_lines > 0 ? std::to_string(st.bad_lines) + " malformed line(s), the last: " + st.last_bad
                                               : "silent";
    quit_ = true;
    reader_.join();
    ::close(fd_);
    throw Error(dev + ": no valid line from the button within " + std::to_string(cfg_.timeout_s) + " s (" + why +
                "; docs/button_serial_protocol.md)");
  }
}

SerialButton::~SerialButton() {
  quit_ = true;
  if (reader_.joinable()) reader_.join();
  if (fd_ >= 0) ::close(fd_);
}

void SerialButton::reader_loop() {
  std::string pending;
  while (!quit_) {
    pollfd p{fd_, POLLIN, 0};
    const int r = poll(&p, 1, 20);
    const double t = now_s();
    if (r > 0 && (p.revents & (POLLHUP | POLLERR)) && !(p.revents & POLLIN)) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (error_.empty()) error_ = cfg_.device + ": the serial port went away";
      return;
    }
    if (r > 0) {
      char buf[512];
      const ssize_t n = ::read(fd_, buf, sizeof buf);
      if (n < 0 && errno != EAGAIN && errno != EINTR) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (error_.empty()) error_ = cfg_.device + ": read failed (" + std::strerror(errno) + ")";
        return;
      }
      for (ssize_t i = 0; i < n; ++i) {
        if (buf[i] == '\n') {
          handle(pending, t);
          pending.clear();
        } else if (pending.size() < 256) {
          pending += buf[i];
        }
      }
    }
    std::lock_guard<std::mutex> lock(mutex_);
    if (last_line_s_ >= 0 && t - last_line_s_ > cfg_.timeout_s && error_.empty())
      error_ = cfg_.device + ": the button sent nothing for " + std::to_string(cfg_.timeout_s) + " s";
  }
}

void SerialButton::handle(const std::string& text, double received_s) {
  std::string why;
  const std::optional<ButtonLine> line = parse_button_line(text, why);
  std::lock_guard<std::mutex> lock(mutex_);
  if (!line) {
    ++stats_.bad_lines;
    stats_.last_bad = why + " in '" + text + "'";
    return;
  }
  ++stats_.lines;
  last_line_s_ = received_s;
  if (line->kind == 'H') {
    stats_.hello = line->text;
    return;
  }
  // unwrap the 32-bit microsecond clock (wraps every ~71.6 min)
  if (line->mcu_us < mcu_last_ && mcu_last_ - line->mcu_us > 0x80000000u) mcu_high_ += 1ull << 32;
  mcu_last_ = line->mcu_us;
  const double mcu_s = static_cast<double>(mcu_high_ + line->mcu_us) * 1e-6;
  const double offset = received_s - mcu_s;
  if (!have_offset_ || offset < offset_s_) offset_s_ = offset;
  have_offset_ = true;
  if (line->kind == 'E') ++stats_.edges;
  timeline_.add(mcu_s + offset_s_, line->contact);
  timeline_.trim(received_s, cfg_.hold_s + 10.0);
}

int SerialButton::contact_at(double t) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return timeline_.contact_at(t);
}
int SerialButton::reported_at(double t) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return timeline_.reported_at(t, cfg_.hold_s);
}
double SerialButton::last_line_s() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_line_s_;
}
bool SerialButton::ok() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return error_.empty();
}
std::string SerialButton::error() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return error_;
}
ButtonStats SerialButton::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}
double SerialButton::clock_offset_s() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return offset_s_;
}

}  // namespace ipress::real
