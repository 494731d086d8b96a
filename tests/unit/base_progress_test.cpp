// ProgressBar: the bar line (count, unit, status such as evaluate's running success rate) in
// terminal mode, plain lines at an interval in lines mode (logs), nothing but the summary line in
// quiet mode.
#include <gtest/gtest.h>

#include "ipress/base/progress.h"

using ipress::ProgressBar;

TEST(Progress, TerminalLineShowsCountAndStatus) {
  ::testing::internal::CaptureStderr();
  {
    ProgressBar bar("evaluate", 4, "rollouts", ProgressBar::Mode::Terminal);
    bar.advance();
    bar.set_status("SR 1/1 100%");
    bar.advance();  // the last redraw within 100 ms may be skipped; the forced one at the end is not
    bar.advance(2);
    bar.finish("done");
  }
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("4/4 rollouts"), std::string::npos) << err;
  EXPECT_NE(err.find("SR 1/1 100%"), std::string::npos) << err;
  const std::string last = err.substr(err.rfind('\r') + 1);
  EXPECT_NE(last.find("evaluate: 4 rollouts in"), std::string::npos) << last;
  EXPECT_EQ(last.find("SR 1/1"), std::string::npos) << "status is not part of the summary line: " << last;
}

TEST(Progress, QuietModePrintsOnlyTheSummary) {
  ::testing::internal::CaptureStderr();
  {
    ProgressBar bar("collect", 2, "episodes", ProgressBar::Mode::Quiet);
    bar.set_status("x");
    bar.advance(2);
    bar.finish();
  }
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(err.find('\r'), std::string::npos) << err;
  EXPECT_NE(err.find("collect: 2 episodes in"), std::string::npos) << err;
}

TEST(Progress, LinesModeWritesPlainLinesAtTheInterval) {
  ::testing::internal::CaptureStderr();
  {
    ProgressBar bar("finetune-ast", 3, "windows", ProgressBar::Mode::Lines);
    bar.advance();  // within the default 30 s of the start: no line
    bar.set_status("loss 0.5");  // still within 30 s: no line
    bar.set_line_interval(0.0);
    bar.advance();  // now a line
    bar.advance();  // complete: no progress line, the summary follows
    bar.finish();
  }
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(err.find('\r'), std::string::npos) << err;
  EXPECT_EQ(err.find("1/3 windows"), std::string::npos) << err;
  EXPECT_NE(err.find("finetune-ast: 2/3 windows, "), std::string::npos) << err;
  EXPECT_NE(err.find("loss 0.5\n"), std::string::npos) << err;
  EXPECT_EQ(err.find("3/3 windows"), std::string::npos) << err;
  EXPECT_NE(err.find("finetune-ast: 3 windows in"), std::string::npos) << err;
}

TEST(Progress, FormatDuration) {
  EXPECT_EQ(ProgressBar::format_duration(12.34), "12.3 s");
  EXPECT_EQ(ProgressBar::format_duration(245), "4 min 05 s");
  EXPECT_EQ(ProgressBar::format_duration(3720), "1 h 02 min");
  EXPECT_EQ(ProgressBar::format_duration(-1), "?");
}
