#include "ipress/base/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

namespace ipress {

ProgressBar::ProgressBar(std::string label, int64_t total, std::string unit, Mode mode)
    : label_(std::move(label)), unit_(std::move(unit)), total_(total) {
  terminal_ = mode == Mode::Terminal || (mode == Mode::Auto && ::isatty(STDERR_FILENO) == 1);
  lines_ = mode == Mode::Lines || (mode == Mode::Auto && !terminal_);
  start_ = last_draw_ = std::chrono::steady_clock::now();
  if (terminal_) {
    std::lock_guard<std::mutex> lock(mu_);
    draw_locked(true);
  }
}

ProgressBar::~ProgressBar() {
  std::lock_guard<std::mutex> lock(mu_);
  if (terminal_ && !finished_) std::fprintf(stderr, "\r\033[K");
}

int64_t ProgressBar::done() const {
  std::lock_guard<std::mutex> lock(mu_);
  return done_;
}

std::string ProgressBar::format_duration(double s) {
  char buf[64];
  if (!(s >= 0) || s > 1e9) return "?";
  if (s < 60)
    std::snprintf(buf, sizeof buf, "%.1f s", s);
  else if (s < 3600)
    std::snprintf(buf, sizeof buf, "%d min %02d s", static_cast<int>(s) / 60, static_cast<int>(s) % 60);
  else
    std::snprintf(buf, sizeof buf, "%d h %02d min", static_cast<int>(s) / 3600, (static_cast<int>(s) % 3600) / 60);
  return buf;
}

void ProgressBar::advance(int64_t n, bool counted_in_rate) {
  std::lock_guard<std::mutex> lock(mu_);
  done_ += n;
  if (!counted_in_rate) skipped_ += n;
  if (terminal_ || lines_) draw_locked(done_ >= total_);
}

void ProgressBar::set_status(std::string status) {
  std::lock_guard<std::mutex> lock(mu_);
  status_ = std::move(status);
  if (terminal_ || lines_) draw_locked(done_ >= total_);
}

void ProgressBar::set_line_interval(double seconds) {
  std::lock_guard<std::mutex> lock(mu_);
  line_interval_s_ = seconds;
}

void ProgressBar::draw_locked(bool force) {
  const auto now = std::chrono::steady_clock::now();
  if (lines_) {  // a plain line now and then; the summary line of finish() marks the end
    if (done_ >= total_ || std::chrono::duration<double>(now - last_draw_).count() < line_interval_s_) return;
  } else if (!force && now - last_draw_ < std::chrono::milliseconds(100)) {
    return;
  }
  last_draw_ = now;
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double rate = elapsed > 0 ? static_cast<double>(done_ - skipped_) / elapsed : 0.0;
  const int width = 30;
  const double frac = total_ > 0 ? std::min(1.0, static_cast<double>(done_) / static_cast<double>(total_)) : 1.0;
  const int filled = static_cast<int>(frac * width);
  std::string bar(static_cast<size_t>(filled), '#');
  bar.resize(width, '.');
  std::string eta = "?";
  if (rate > 0) eta = format_duration(static_cast<double>(total_ - done_) / rate);
  if (lines_) {
    std::fprintf(stderr, "%s: %lld/%lld %s, %.2f/s, ETA %s%s%s\n", label_.c_str(), static_cast<long long>(done_),
                 static_cast<long long>(total_), unit_.c_str(), rate, eta.c_str(), status_.empty() ? "" : ", ",
                 status_.c_str());
    std::fflush(stderr);
    return;
  }
  std::fprintf(stderr, "\r\033[K%s [%s] %lld/%lld %s  %.2f/s  ETA %s%s%s", label_.c_str(), bar.c_str(),
               static_cast<long long>(done_), static_cast<long long>(total_), unit_.c_str(), rate, eta.c_str(),
               status_.empty() ? "" : "  ", status_.c_str());
  std::fflush(stderr);
}

void ProgressBar::finish(const std::string& extra) {
  std::lock_guard<std::mutex> lock(mu_);
  if (finished_) return;
  finished_ = true;
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double per_min = elapsed > 0 ? 60.0 * static_cast<double>(done_ - skipped_) / elapsed : 0.0;
  if (terminal_) std::fprintf(stderr, "\r\033[K");
  std::string resumed;
  if (skipped_ > 0) resumed = " (" + std::to_string(skipped_) + " resumed)";
  std::fprintf(stderr, "%s: %lld %s%s in %s, %.1f/min%s%s\n", label_.c_str(), static_cast<long long>(done_),
               unit_.c_str(), resumed.c_str(), format_duration(elapsed).c_str(), per_min, extra.empty() ? "" : ", ",
               extra.c_str());
  std::fflush(stderr);
}

}  // namespace ipress
