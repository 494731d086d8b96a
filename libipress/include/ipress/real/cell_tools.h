#pragma once
// The real cell's two setup tools: `ipress cell-check` (each device on its own, what it sees,
// without moving the arm) and `ipress cell-teach` (records the button's pose and the start box).
#include <cstdio>
#include <functional>
#include <string>

#include "ipress/real/real_cell.h"

namespace ipress::real {

/// Connects to each device of config in turn, without sending the robot program (nothing moves),
/// and prints one line per device to out: the controller's version, robot mode, safety state and
/// TCP pose; the camera's size, reported and measured frame rate; the microphone's level over
/// listen_s; the button's hello, state and line rate. A device that fails prints its error.
/// Returns true when every device answered.
bool check_cell(const RealCellConfig& config, std::FILE* out, double listen_s = 1.0);

/// Connects to the arm without sending the program (the operator moves it in freedrive), asks
/// wait_for_operator to return when the fingertip rests on the centre of the cap top, and
/// returns config with button_top_m = that TCP position, taught = true, and the workspace box
/// around it: the start box (start_half_xy_m, start_min/max_height_m above the cap) plus
/// margin_m on every side, and down to press_depth_m below the cap top. ipress::Error if the arm
/// does not answer or reports a safety stop.
RealCellConfig teach_cell(RealCellConfig config, const std::function<void()>& wait_for_operator, std::FILE* out,
                          double margin_m = 0.03, double press_depth_m = 0.01);

}  // namespace ipress::real
