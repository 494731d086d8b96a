#pragma once
// Sounds mixed into the click detector's training windows so that it keys on the click alone:
// foreign sounds (FinetuneOptions::distractor_mix) and the robot's own motor sound
// (FinetuneOptions::motor_mix), both synthesised with the cell's microphone model
// (audio/microphone.h) and turned into log-mel rows as the AST hears them.
#include <cstdint>
#include <vector>

namespace ipress::ast {

/// The distractor track of FinetuneOptions::distractor_mix: raw log-mel rows (frames x 128) of
/// `seconds` of distractor-only microphone audio (48 kHz -> 16 kHz -> Kaldi fbank).
std::vector<float> distractor_track_fbank(double seconds, double rate_hz, uint64_t seed);
/// FinetuneOptions::motor_mix's track: raw log-mel rows of `seconds` of the cell microphone's motor
/// sound alone (no room noise, distractors or contact), the fingertip moving in segments of 0.3-3 s
/// at constant speeds (a third at rest, the others uniform in 5-100 % of max_speed_mps) with 0.2-s ramps
/// between them; a new microphone (motor pitch) every 15 s.
std::vector<float> motor_track_fbank(double seconds, double max_speed_mps, uint64_t seed);
/// Adds (power addition per cell) rows [frame0, frame0 + frames) of track to window (frames x 128).
void mix_log_mel(float* window, int64_t frames, const std::vector<float>& track, int64_t frame0);

}  // namespace ipress::ast
