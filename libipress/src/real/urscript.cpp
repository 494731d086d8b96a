#include "ipress/real/urscript.h"

#include <fcntl.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "ipress/base/error.h"

namespace ipress::real {
namespace {

std::string num(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

}  // namespace

std::string urscript_program(const UrScriptConfig& c) {
  if (c.register_base < 0 || c.register_base + 3 > 47)
    throw Error("urscript: register_base must leave 4 registers within 0..47, got " + std::to_string(c.register_base));
  if (!(c.controller_period_s > 0 && c.controller_period_s <= 0.01))
    throw Error("urscript: controller_period_s must be in (0, 0.01], got " + num(c.controller_period_s));
  if (c.stale_cycles < 1) throw Error("urscript: stale_cycles must be >= 1, got " + std::to_string(c.stale_cycles));
  if (!(c.acceleration_mps2 > 0 && c.acceleration_mps2 <= 5))
    throw Error("urscript: acceleration_mps2 must be in (0, 5], got " + num(c.acceleration_mps2));
  if (!(c.max_speed_mps > 0 && c.max_speed_mps <= 0.5))
    throw Error("urscript: max_speed_mps must be in (0, 0.5], got " + num(c.max_speed_mps));
  const int b = c.register_base;
  const std::string beat = std::to_string(b), seq = std::to_string(b + 1), mode = std::to_string(b + 2);
  const std::string acc = num(c.acceleration_mps2), dt = num(c.controller_period_s);
  std::string s;
  s += "def ipress_cell():\n";
  s += "  # written by ipress (real/urscript.h): speed commands from RTDE registers, heartbeat watchdog\n";
  s += "  write_output_integer_register(" + mode + ", 1)\n";
  s += "  last_beat = read_input_integer_register(" + beat + ")\n";
  s += "  last_seq = read_input_integer_register(" + seq + ")\n";
  s += "  stale = 0\n";
  s += "  remaining = 0\n";
  s += "  vx = 0.0\n  vy = 0.0\n  vz = 0.0\n";
  s += "  while True:\n";
  s += "    beat = read_input_integer_register(" + beat + ")\n";
  s += "    if beat != last_beat:\n      last_beat = beat\n      stale = 0\n    else:\n      stale = stale + 1\n    end\n";
  s += "    if stale > " + std::to_string(c.stale_cycles) + ":\n";
  s += "      stopl(" + acc + ")\n";
  s += "      write_output_integer_register(" + mode + ", 2)\n";
  s += "      textmsg(\"ipress: client heartbeat stale, arm stopped\")\n";
  s += "      halt\n    end\n";
  s += "    mode = read_input_integer_register(" + mode + ")\n";
  s += "    if mode == 2:\n      stopl(" + acc + ")\n      write_output_integer_register(" + mode + ", 3)\n      halt\n    end\n";
  s += "    seq = read_input_integer_register(" + seq + ")\n";
  s += "    if seq != last_seq:\n";
  s += "      last_seq = seq\n";
  s += "      vx = read_input_float_register(" + std::to_string(b) + ")\n";
  s += "      vy = read_input_float_register(" + std::to_string(b + 1) + ")\n";
  s += "      vz = read_input_float_register(" + std::to_string(b + 2) + ")\n";
  s += "      n = sqrt(vx * vx + vy * vy + vz * vz)\n";
  s += "      if n > " + num(c.max_speed_mps) + ":\n";
  s += "        vx = vx * " + num(c.max_speed_mps) + " / n\n";
  s += "        vy = vy * " + num(c.max_speed_mps) + " / n\n";
  s += "        vz = vz * " + num(c.max_speed_mps) + " / n\n      end\n";
  s += "      remaining = floor(read_input_float_register(" + std::to_string(b + 3) + ") / " + dt + " + 0.5)\n";
  s += "    end\n";
  s += "    write_output_integer_register(" + beat + ", last_beat)\n";
  s += "    write_output_integer_register(" + seq + ", last_seq)\n";
  s += "    if mode == 1 and remaining > 0:\n";
  s += "      speedl([vx, vy, vz, 0, 0, 0], " + acc + ", " + dt + ")\n";
  s += "      remaining = remaining - 1\n";
  s += "    else:\n";
  s += "      speedl([0, 0, 0, 0, 0, 0], " + acc + ", " + dt + ")\n";
  s += "    end\n";
  s += "  end\n";
  s += "end\n";
  s += "ipress_cell()\n";
  return s;
}

void send_urscript(const std::string& host, int port, const std::string& program, double timeout_s) {
  const std::string where = "URScript interface at " + host + ":" + std::to_string(port);
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  const int rc = getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &res);
  if (rc != 0) throw Error(where + ": cannot resolve the host (" + gai_strerror(rc) + ")");
  int fd = -1;
  std::string last = "no address";
  for (addrinfo* a = res; a && fd < 0; a = a->ai_next) {
    fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) continue;
    timeval tv{static_cast<time_t>(timeout_s), static_cast<suseconds_t>((timeout_s - std::floor(timeout_s)) * 1e6)};
    setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
    if (connect(fd, a->ai_addr, a->ai_addrlen) < 0) {
      last = std::strerror(errno);
      ::close(fd);
      fd = -1;
    }
  }
  freeaddrinfo(res);
  if (fd < 0) throw Error(where + ": cannot connect (" + last + ")");
  size_t off = 0;
  while (off < program.size()) {
    const ssize_t n = ::send(fd, program.data() + off, program.size() - off, MSG_NOSIGNAL);
    if (n <= 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      throw Error(where + ": sending the program failed (" + why + ")");
    }
    off += static_cast<size_t>(n);
  }
  ::close(fd);
}

}  // namespace ipress::real
