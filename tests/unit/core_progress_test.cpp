// ProgressBar: the bar line (count, unit, status such as evaluate's running success rate) in
// terminal mode, nothing but the summary line in quiet mode.
#include <gtest/gtest.h>

#include "ipress/core/progress.h"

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

TEST(Progress, FormatDuration) {
  EXPECT_EQ(ProgressBar::format_duration(12.34), "12.3 s");
  EXPECT_EQ(ProgressBar::format_duration(245), "4 min 05 s");
  EXPECT_EQ(ProgressBar::format_duration(3720), "1 h 02 min");
  EXPECT_EQ(ProgressBar::format_duration(-1), "?");
}
