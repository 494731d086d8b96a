#pragma once
// Test helper: an RTDE server on loopback, written for the tests from UR's public RTDE guide and
// independent of libipress's client (its own byte handling), plus a script port that takes the
// URScript program. It plays a controller with one simulated TCP: version negotiation ('V', only
// the versions in `accepted_versions`), controller version ('v'), output/input recipe setup ('O',
// 'I'; unknown names answer NOT_FOUND), start/pause ('S', 'P'), text messages ('M'), and data
// packages ('U') at the requested frequency. Once a program arrived on the script port, it does
// what real/urscript.h's program does (the contract, emulated here, not run): a new command
// sequence number applies the speed registers for the duration register, then holds; mode 2 or a
// heartbeat unchanged for stale_s stops the motion and sets program state 3 or 2. Below
// surface_z_m the TCP force is stiffness * depth (+z), so a press can trip a force limit.
// Faults: drop the connection after N packages, a protective stop (safety 3, motion halted) from
// package N, and late packages (a pause of late_ms before every late_every-th package).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace ipress::testing {

struct RtdeTestServerOptions {
  std::vector<int> accepted_versions = {2};
  std::array<uint32_t, 4> controller_version = {5, 11, 1, 108318};
  bool offer_safety_status = true;  // false: like a controller without it (NOT_FOUND)
  std::array<double, 3> start_pos = {0.3, -0.2, 0.25};
  double surface_z_m = -1.0;        // below it the TCP meets a spring
  double surface_stiffness_n_per_m = 5000;
  double stale_s = 0.2;
  int64_t drop_after_packages = -1;
  int64_t protective_stop_at_package = -1;
  int64_t late_every = 0;
  int late_ms = 0;
};

class RtdeTestServer {
 public:
  using Options = RtdeTestServerOptions;


  RtdeTestServer() : RtdeTestServer(Options()) {}
  explicit RtdeTestServer(Options o) : opt_(o) {
    pos_ = o.start_pos;
    rtde_fd_ = listen_on(rtde_port_);
    script_fd_ = listen_on(script_port_);
    rtde_thread_ = std::thread([this] { serve_rtde(); });
    script_thread_ = std::thread([this] { serve_script(); });
  }
  ~RtdeTestServer() {
    quit_ = true;
    rtde_thread_.join();
    script_thread_.join();
    ::close(rtde_fd_);
    ::close(script_fd_);
  }

  int rtde_port() const { return rtde_port_; }
  int script_port() const { return script_port_; }

  // What the server saw (thread-safe copies).
  std::string program() const { std::lock_guard<std::mutex> l(m_); return program_; }
  std::vector<char> package_types() const { std::lock_guard<std::mutex> l(m_); return types_seen_; }
  std::vector<std::string> output_names() const { std::lock_guard<std::mutex> l(m_); return out_names_; }
  double output_frequency() const { std::lock_guard<std::mutex> l(m_); return out_freq_; }
  std::vector<std::string> messages() const { std::lock_guard<std::mutex> l(m_); return messages_; }
  int64_t packages_sent() const { return sent_.load(); }
  int64_t input_packages() const { return inputs_received_.load(); }
  int connections() const { return connections_.load(); }
  std::array<double, 3> position() const { std::lock_guard<std::mutex> l(m_); return pos_; }
  int program_state() const { std::lock_guard<std::mutex> l(m_); return program_state_; }
  double max_speed_seen() const { std::lock_guard<std::mutex> l(m_); return max_speed_; }
  /// The controller time at which the motion was stopped by the watchdog (-1: never).
  double watchdog_stop_time() const { std::lock_guard<std::mutex> l(m_); return watchdog_t_; }
  double last_heartbeat_time() const { std::lock_guard<std::mutex> l(m_); return beat_t_; }
  void set_surface(double z) { std::lock_guard<std::mutex> l(m_); opt_.surface_z_m = z; }

 private:
  static void put16(std::vector<uint8_t>& b, uint16_t v) { b.push_back(v >> 8); b.push_back(v & 0xff); }
  static void put32(std::vector<uint8_t>& b, uint32_t v) { for (int s = 24; s >= 0; s -= 8) b.push_back((v >> s) & 0xff); }
  static void putd(std::vector<uint8_t>& b, double d) {
    uint64_t u;
    std::memcpy(&u, &d, 8);
    for (int s = 56; s >= 0; s -= 8) b.push_back((u >> s) & 0xff);
  }
  static uint32_t get32(const uint8_t* p) { return (uint32_t(p[0]) << 24) | (uint32_t(p[1]) << 16) | (uint32_t(p[2]) << 8) | p[3]; }
  static double getd(const uint8_t* p) {
    uint64_t u = 0;
    for (int i = 0; i < 8; ++i) u = (u << 8) | p[i];
    double d;
    std::memcpy(&d, &u, 8);
    return d;
  }

  static int listen_on(int& port) {
    const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    const int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
    listen(fd, 4);
    socklen_t len = sizeof a;
    getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
    port = ntohs(a.sin_port);
    return fd;
  }
  // Waits for a client; the simulated controller (motion, watchdog) keeps running meanwhile when
  // `simulate`, as the program on a real controller does whether or not a client is connected.
  int accept_one(int lfd, bool simulate) {
    while (!quit_) {
      pollfd p{lfd, POLLIN, 0};
      if (poll(&p, 1, simulate ? 2 : 20) > 0) return accept4(lfd, nullptr, nullptr, SOCK_CLOEXEC);
      if (simulate) advance(now_s());
    }
    return -1;
  }

  void serve_script() {
    while (!quit_) {
      const int fd = accept_one(script_fd_, false);
      if (fd < 0) return;
      std::string text;
      char buf[4096];
      for (;;) {
        pollfd p{fd, POLLIN, 0};
        if (poll(&p, 1, 200) <= 0) break;
        const ssize_t n = recv(fd, buf, sizeof buf, 0);
        if (n <= 0) break;
        text.append(buf, static_cast<size_t>(n));
      }
      ::close(fd);
      std::lock_guard<std::mutex> l(m_);
      program_ = text;
      program_state_ = 1;
      beat_t_ = now_s();
    }
  }

  static void send_all(int fd, const std::vector<uint8_t>& b) {
    size_t off = 0;
    while (off < b.size()) {
      const ssize_t n = send(fd, b.data() + off, b.size() - off, MSG_NOSIGNAL);
      if (n <= 0) return;
      off += static_cast<size_t>(n);
    }
  }
  static void reply(int fd, char type, const std::vector<uint8_t>& payload) {
    std::vector<uint8_t> b;
    put16(b, static_cast<uint16_t>(payload.size() + 3));
    b.push_back(static_cast<uint8_t>(type));
    b.insert(b.end(), payload.begin(), payload.end());
    send_all(fd, b);
  }

  // The variables this controller offers, by name -> type.
  std::string output_type(const std::string& n) const {
    static const std::map<std::string, std::string> known = {
        {"timestamp", "DOUBLE"}, {"actual_TCP_pose", "VECTOR6D"}, {"actual_TCP_force", "VECTOR6D"},
        {"robot_mode", "INT32"}, {"safety_mode", "INT32"},        {"runtime_state", "UINT32"}};
    if (n == "safety_status") return opt_.offer_safety_status ? "INT32" : "NOT_FOUND";
    auto it = known.find(n);
    if (it != known.end()) return it->second;
    if (n.rfind("output_int_register_", 0) == 0) return "INT32";
    if (n.rfind("output_double_register_", 0) == 0) return "DOUBLE";
    return "NOT_FOUND";
  }
  static std::string input_type(const std::string& n) {
    if (n.rfind("input_int_register_", 0) == 0) return "INT32";
    if (n.rfind("input_double_register_", 0) == 0) return "DOUBLE";
    return "NOT_FOUND";
  }
  static std::vector<std::string> split(const std::string& s) {
    std::vector<std::string> v;
    size_t a = 0;
    for (;;) {
      const size_t b = s.find(',', a);
      v.push_back(s.substr(a, b == std::string::npos ? std::string::npos : b - a));
      if (b == std::string::npos) return v;
      a = b + 1;
    }
  }
  double now_s() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(); }

  // The register contract of real/urscript.h, base 24 (the emulated program).
  void apply_inputs(const std::vector<std::string>& names, const uint8_t* p) {
    std::lock_guard<std::mutex> l(m_);
    for (const std::string& n : names) {
      if (n.rfind("input_int_register_", 0) == 0) {
        ints_[std::stoi(n.substr(19))] = static_cast<int32_t>(get32(p));
        p += 4;
      } else {
        doubles_[std::stoi(n.substr(22))] = getd(p);
        p += 8;
      }
    }
    if (program_state_ != 1) return;
    if (ints_[24] != last_beat_) {
      last_beat_ = ints_[24];
      beat_t_ = now_s();
    }
    if (ints_[26] == 2) {
      vel_ = {0, 0, 0};
      program_state_ = 3;
      return;
    }
    if (ints_[25] != last_seq_) {
      last_seq_ = ints_[25];
      vel_ = {doubles_[24], doubles_[25], doubles_[26]};
      cmd_start_ = now_s();
      until_ = cmd_start_ + doubles_[27];
      max_speed_ = std::max(max_speed_, std::sqrt(vel_[0] * vel_[0] + vel_[1] * vel_[1] + vel_[2] * vel_[2]));
    }
    if (ints_[26] != 1) until_ = 0;
  }

  void advance(double t) {
    std::lock_guard<std::mutex> l(m_);
    const double dt = t - last_advance_;
    last_advance_ = t;
    if (program_state_ == 1 && t - beat_t_ > opt_.stale_s) {
      // the program stops when the heartbeat has been stale for stale_s: motion up to then counts
      const double stop_t = beat_t_ + opt_.stale_s;
      const double a = std::max(t - dt, cmd_start_), b = std::min(stop_t, until_);
      if (safety_ == 1 && b > a)
        for (int i = 0; i < 3; ++i) pos_[i] += vel_[i] * (b - a);
      program_state_ = 2;
      watchdog_t_ = stop_t;
      return;
    }
    // the part of (t - dt, t] inside the command's [start, until), so a late call integrates exactly
    const double a = std::max(t - dt, cmd_start_), b = std::min(t, until_);
    if (program_state_ == 1 && safety_ == 1 && b > a)
      for (int i = 0; i < 3; ++i) pos_[i] += vel_[i] * (b - a);
  }

  std::vector<uint8_t> data_payload(double t) {
    std::lock_guard<std::mutex> l(m_);
    std::vector<uint8_t> b;
    b.push_back(out_id_);
    for (const std::string& n : out_names_) {
      if (n == "timestamp") putd(b, t);
      else if (n == "actual_TCP_pose") {
        for (int i = 0; i < 3; ++i) putd(b, pos_[i]);
        putd(b, 0.0), putd(b, 3.14159), putd(b, 0.0);
      } else if (n == "actual_TCP_force") {
        const double depth = opt_.surface_z_m - pos_[2];
        putd(b, 0.0), putd(b, 0.0), putd(b, depth > 0 ? opt_.surface_stiffness_n_per_m * depth : 0.0);
        putd(b, 0.0), putd(b, 0.0), putd(b, 0.0);
      } else if (n == "robot_mode") put32(b, 7);
      else if (n == "safety_status" || n == "safety_mode") put32(b, static_cast<uint32_t>(safety_));
      else if (n == "runtime_state") put32(b, program_state_ == 1 ? 2 : 1);
      else if (n == "output_int_register_24") put32(b, static_cast<uint32_t>(last_beat_));
      else if (n == "output_int_register_25") put32(b, static_cast<uint32_t>(last_seq_));
      else if (n == "output_int_register_26") put32(b, static_cast<uint32_t>(program_state_));
      else if (n.rfind("output_int_register_", 0) == 0) put32(b, 0);
      else putd(b, 0.0);
    }
    return b;
  }

  void serve_rtde() {
    while (!quit_) {
      const int fd = accept_one(rtde_fd_, true);
      if (fd < 0) return;
      ++connections_;
      const int one = 1;
      setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
      session(fd);
      ::close(fd);
    }
  }

  void session(int fd) {
    std::vector<uint8_t> in;
    std::vector<std::string> in_names;
    bool streaming = false;
    int64_t n_sent = 0;
    double period = 0.002, next = now_s();
    while (!quit_) {
      // incoming
      pollfd p{fd, POLLIN, 0};
      const double wait = streaming ? std::max(0.0, next - now_s()) : 0.02;
      if (poll(&p, 1, static_cast<int>(wait * 1000)) > 0) {
        uint8_t buf[4096];
        const ssize_t n = recv(fd, buf, sizeof buf, 0);
        if (n <= 0) return;
        in.insert(in.end(), buf, buf + n);
      }
      while (in.size() >= 3 && in.size() >= size_t((in[0] << 8) | in[1])) {
        const size_t size = (in[0] << 8) | in[1];
        const char type = static_cast<char>(in[2]);
        const std::vector<uint8_t> pl(in.begin() + 3, in.begin() + size);
        in.erase(in.begin(), in.begin() + size);
        {
          std::lock_guard<std::mutex> l(m_);
          if (type != 'U') types_seen_.push_back(type);
        }
        if (type == 'V') {
          const int v = (pl[0] << 8) | pl[1];
          bool ok = false;
          for (int a : opt_.accepted_versions) ok = ok || a == v;
          reply(fd, 'V', {static_cast<uint8_t>(ok ? 1 : 0)});
        } else if (type == 'v') {
          std::vector<uint8_t> b;
          for (uint32_t x : opt_.controller_version) put32(b, x);
          reply(fd, 'v', b);
        } else if (type == 'O') {
          const double f = getd(pl.data());
          const std::vector<std::string> names = split(std::string(pl.begin() + 8, pl.end()));
          std::string types;
          bool ok = true;
          for (const std::string& n : names) {
            const std::string t = output_type(n);
            ok = ok && t != "NOT_FOUND";
            types += (types.empty() ? "" : ",") + t;
          }
          std::vector<uint8_t> b = {static_cast<uint8_t>(ok ? 1 : 0)};
          b.insert(b.end(), types.begin(), types.end());
          if (ok) {
            std::lock_guard<std::mutex> l(m_);
            out_names_ = names;
            out_freq_ = f;
            out_id_ = 1;
            period = 1.0 / f;
          }
          reply(fd, 'O', b);
        } else if (type == 'I') {
          const std::vector<std::string> names = split(std::string(pl.begin(), pl.end()));
          std::string types;
          bool ok = true;
          for (const std::string& n : names) {
            const std::string t = input_type(n);
            ok = ok && t != "NOT_FOUND";
            types += (types.empty() ? "" : ",") + t;
          }
          std::vector<uint8_t> b = {static_cast<uint8_t>(ok ? 2 : 0)};
          b.insert(b.end(), types.begin(), types.end());
          if (ok) in_names = names;
          reply(fd, 'I', b);
        } else if (type == 'S') {
          streaming = true;
          next = now_s();
          reply(fd, 'S', {1});
        } else if (type == 'P') {
          streaming = false;
          reply(fd, 'P', {1});
        } else if (type == 'M') {
          const size_t n = pl[0];
          std::lock_guard<std::mutex> l(m_);
          messages_.emplace_back(pl.begin() + 1, pl.begin() + 1 + static_cast<std::ptrdiff_t>(n));
        } else if (type == 'U') {
          if (pl.size() >= 1 && pl[0] == 2) {
            apply_inputs(in_names, pl.data() + 1);
            ++inputs_received_;
          }
        }
      }
      if (!streaming || now_s() < next) continue;
      // one output package per period
      if (opt_.drop_after_packages >= 0 && n_sent >= opt_.drop_after_packages) {
        shutdown(fd, SHUT_RDWR);
        return;
      }
      if (opt_.late_every > 0 && n_sent > 0 && n_sent % opt_.late_every == 0)
        std::this_thread::sleep_for(std::chrono::milliseconds(opt_.late_ms));
      if (opt_.protective_stop_at_package >= 0 && n_sent >= opt_.protective_stop_at_package) {
        std::lock_guard<std::mutex> l(m_);
        safety_ = 3;
      }
      const double t = now_s();
      advance(t);
      reply(fd, 'U', data_payload(t));
      ++n_sent;
      ++sent_;
      next += period;
      if (next < now_s() - 0.05) next = now_s();  // after a deliberate pause, do not burst
    }
  }

  Options opt_;
  int rtde_fd_ = -1, script_fd_ = -1, rtde_port_ = 0, script_port_ = 0;
  std::thread rtde_thread_, script_thread_;
  std::atomic<bool> quit_{false};
  std::atomic<int64_t> sent_{0}, inputs_received_{0};
  std::atomic<int> connections_{0};
  const std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
  mutable std::mutex m_;
  std::string program_;
  std::vector<char> types_seen_;
  std::vector<std::string> out_names_, messages_;
  double out_freq_ = 0;
  uint8_t out_id_ = 1;
  std::map<int, int32_t> ints_;
  std::map<int, double> doubles_;
  int32_t last_beat_ = 0, last_seq_ = 0;
  int program_state_ = 0, safety_ = 1;
  double last_advance_ = 0, beat_t_ = 0, cmd_start_ = 0, until_ = 0, watchdog_t_ = -1, max_speed_ = 0;
  std::array<double, 3> pos_{}, vel_{};
};

}  // namespace ipress::testing
