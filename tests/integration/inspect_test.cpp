// `ipress inspect`: the summary of a (synthetic) dataset with its peak-force quantiles computed here
// independently, and clear non-zero exits for files that are not ipress datasets or are broken.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "ipress/data/dataset.h"
#include "support/run_command.h"
#include "support/temp_dir.h"
#include "unit/data_test_episode.h"

namespace fs = std::filesystem;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;
using namespace ipress::data;

namespace {

using ipress::testing::TempDir;

std::string make_dataset(const TempDir& dir, int n, std::vector<double>& peaks_of_successes) {
  const std::string path = dir.file("d.h5");
  h5::File f = h5::File::create(path);
  h5::Group data = f.create_group("data");
  std::vector<std::string> names;
  for (int i = 0; i < n; ++i) {
    const auto rec = testing_support::synthetic_episode(1000 + i, i);
    if (rec.success) peaks_of_successes.push_back(rec.peak_fz_n);
    names.push_back(episode_name(EpisodeKind::Demos, i));
    write_episode(data, names.back(), rec);
  }
  std::vector<std::string> train, valid;
  split_train_valid(names, 0.2, 1, train, valid);
  DatasetInfo info;
  finish_dataset(f, info, train, valid);
  return path;
}

}  // namespace

TEST(InspectCli, SummarisesAndValidates) {
  TempDir dir;
  std::vector<double> peaks;
  const std::string path = make_dataset(dir, 9, peaks);
  const auto r = run_command(ipress_binary() + " inspect " + path);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::sort(peaks.begin(), peaks.end());
  // 9 synthetic episodes: index % 3 == 2 fail -> 6 successes; median of 6 = mean of the middle two
  ASSERT_EQ(peaks.size(), 6u);
  char median[64];
  std::snprintf(median, sizeof median, "median %.2f", 0.5 * (peaks[2] + peaks[3]));
  for (const std::string& s : {std::string("episodes:        9 (train 7, valid 2)"), std::string("success:         6/9"),
                              std::string(median), std::string("arcade_24mm (4)"), std::string("tactile_12mm (5)"),
                              std::string("8x12 RGB"), std::string("schema check:    ok")})
    EXPECT_NE(r.output.find(s), std::string::npos) << s << "\n" << r.output;
}

TEST(InspectCli, RejectsNonIpressAndBrokenFiles) {
  TempDir dir;
  {
    h5::File f = h5::File::create(dir.file("other.h5"));
    f.write_dataset("x", std::vector<float>{1, 2, 3}, {3});
  }
  auto r = run_command(ipress_binary() + " inspect " + dir.file("other.h5"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("not an ipress dataset"), std::string::npos) << r.output;

  std::ofstream(dir.file("text.h5")) << "plain text";
  r = run_command(ipress_binary() + " inspect " + dir.file("text.h5"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("not an HDF5 file"), std::string::npos) << r.output;

  r = run_command(ipress_binary() + " inspect " + dir.file("missing.h5"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("no such file"), std::string::npos) << r.output;

  // a truncated copy of a good file (as a crash mid-write without the temp+rename would leave)
  std::vector<double> peaks;
  const std::string good = make_dataset(dir, 3, peaks);
  fs::copy_file(good, dir.file("truncated.h5"));
  fs::resize_file(dir.file("truncated.h5"), fs::file_size(good) / 2);
  r = run_command(ipress_binary() + " inspect " + dir.file("truncated.h5"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("ipress: error:"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("truncated.h5"), std::string::npos) << r.output;

  // a missing dataset is named
  {
    h5::File f = h5::File::open(good, h5::File::Mode::ReadWrite);
    f.open_group("data/demo_2/ft").remove("wrench");
  }
  r = run_command(ipress_binary() + " inspect " + good);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("/data/demo_2/ft/wrench: dataset missing"), std::string::npos) << r.output;
}
