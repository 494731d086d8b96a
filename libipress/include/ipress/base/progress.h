#pragma once
// Progress of a long stage on stderr: a bar with count, rate and ETA redrawn in place (at most
// ~10 times a second) when stderr is a terminal; otherwise (a log file, CI) one plain line every
// 30 s ("finetune-ast epoch 1/3: 400/800 windows, 5.80/s, ETA 1 min 08 s"). finish() prints one
// summary line in every mode ("collect: 20 episodes in 41.2 s, 29.1/min").
// advance() is thread-safe. Timing is wall-clock and only ever printed, never part of results.
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace ipress {

class ProgressBar {
 public:
  enum class Mode { Auto, Terminal, Lines, Quiet };  // Auto: Terminal if isatty(stderr), else Lines
  /// label: printed first ("collect"); unit: plural noun of the items ("episodes").
  ProgressBar(std::string label, int64_t total, std::string unit = "items", Mode mode = Mode::Auto);
  ~ProgressBar();  // clears an unfinished bar line
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  /// Counts n more items done (also those skipped, e.g. resumed: pass counted_in_rate = false so
  /// the rate and ETA reflect only the work done now).
  void advance(int64_t n = 1, bool counted_in_rate = true);
  /// Sets a short status shown at the end of the bar line (e.g. evaluate's running success rate
  /// "SR 9/12 75%"); thread-safe; redraws like advance(). Not part of the summary line.
  void set_status(std::string status);
  /// Prints the summary line (once), extra appended after a comma if not empty.
  void finish(const std::string& extra = "");

  bool terminal() const { return terminal_; }
  /// Lines mode: seconds between two progress lines (default 30).
  void set_line_interval(double seconds);
  int64_t done() const;
  /// "12.3 s", "4 min 05 s", "1 h 02 min"
  static std::string format_duration(double seconds);

 private:
  void draw_locked(bool force);

  std::string label_, unit_, status_;
  int64_t total_ = 0, done_ = 0, skipped_ = 0;
  bool terminal_ = false, lines_ = false, finished_ = false;
  double line_interval_s_ = 30.0;
  std::chrono::steady_clock::time_point start_, last_draw_;
  mutable std::mutex mu_;
};

}  // namespace ipress
