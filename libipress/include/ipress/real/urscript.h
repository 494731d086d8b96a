#pragma once
// The URScript program the real cell sends to the controller on connect (the secondary interface,
// TCP 30002, takes a program as plain text and runs it at once). It runs at the controller's 500 Hz
// and is the only thing that moves the arm:
//   input_int_register  B+0  heartbeat: the client increments it (~100 Hz); if it has not changed
//                            for stale_cycles controller cycles (~2 control ticks) the program
//                            decelerates the arm with stopl, reports state 2 and ends (halt): a
//                            killed client or a dropped link never leaves the arm moving.
//   input_int_register  B+1  command sequence number: a new value starts a Cartesian speed command
//   input_int_register  B+2  mode: 1 move, 0 hold (zero speed), 2 stop the arm and end the program
//   input_double_register B+0..B+2  TCP speed in the base frame [m/s] (x, y, z; orientation held)
//   input_double_register B+3       how long to apply it [s]; afterwards the arm holds (speedl 0)
//   output_int_register B+0  heartbeat echo, B+1 command echo, B+2 program state (1 running,
//                            2 stopped by the watchdog, 3 stopped on request)
// The program clamps the commanded speed to max_speed_mps itself, a second cap behind the
// client's. B = register_base (24: the range the guide leaves to external RTDE clients).
#include <string>

namespace ipress::real {

struct UrScriptConfig {
  int register_base = 24;
  double controller_period_s = 0.002;  // e-Series: 500 Hz
  int stale_cycles = 100;              // 0.2 s at 500 Hz = two 10 Hz ticks
  double acceleration_mps2 = 0.5;
  double max_speed_mps = 0.1;
};

/// The program text (deterministic for a config). ipress::Error for out-of-range parameters.
std::string urscript_program(const UrScriptConfig& config);

/// Sends a program to host:port (the secondary interface) and closes; ipress::Error naming the
/// address if it cannot connect or send within timeout_s.
void send_urscript(const std::string& host, int port, const std::string& program, double timeout_s);

}  // namespace ipress::real
