// runs/collect.h with a synthetic episode source: thread-count independence, the output/parts rules,
// error propagation, and crash safety (a forked collect is SIGKILLed mid-run; then --resume).
#include "ipress/runs/collect.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "ipress/base/error.h"
#include "ipress/data/dataset.h"
#include "unit/data_test_episode.h"

#include "support/error_of.h"

namespace fs = std::filesystem;
using namespace ipress;
using ipress::testing::error_of;
using namespace ipress::data;
using namespace ipress::runs;

namespace {

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() / ("ipress_collect_test_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::permissions(path, fs::perms::owner_all, fs::perm_options::add, ec);
    fs::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

const std::string kEnv = R"({"source": "synthetic"})";

EpisodeSource synthetic(int sleep_ms = 0) {
  return [sleep_ms](uint64_t seed, int64_t index, int) {
    if (sleep_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(sleep_ms));
    return testing_support::synthetic_episode(seed, index);
  };
}

CollectOptions options(const std::string& out, int64_t n, int threads) {
  CollectOptions o;
  o.episodes = n;
  o.out = out;
  o.seed = 11;
  o.threads = threads;
  o.valid_fraction = 0.2;
  o.progress = false;
  return o;
}

// Same data in both files (datasets and the attributes that are not timestamps/versions).
void expect_same_data(const std::string& a, const std::string& b) {
  DatasetReader ra(a), rb(b);
  ASSERT_EQ(ra.episodes(), rb.episodes());
  for (const std::string& name : ra.episodes())
    EXPECT_TRUE(testing_support::same_episode(ra.load(name), rb.load(name))) << name;
  EXPECT_EQ(ra.mask("train"), rb.mask("train"));
  EXPECT_EQ(ra.mask("valid"), rb.mask("valid"));
  EXPECT_EQ(ra.info().env_json, rb.info().env_json);
  EXPECT_EQ(ra.info().total, rb.info().total);
}

}  // namespace

TEST(DataCollect, ResultIndependentOfThreadCount) {
  TempDir dir;
  const auto s1 = collect_episodes(options(dir.file("t1.h5"), 7, 1), synthetic(), kEnv);
  collect_episodes(options(dir.file("t3.h5"), 7, 3), synthetic(), kEnv);
  EXPECT_EQ(s1.episodes, 7);
  validate_dataset(dir.file("t1.h5"));
  expect_same_data(dir.file("t1.h5"), dir.file("t3.h5"));
  EXPECT_FALSE(fs::exists(dir.file("t1.h5.parts")));
  EXPECT_FALSE(fs::exists(dir.file("t1.h5.tmp")));
  // episode i holds the record of its derived seed
  DatasetReader r(dir.file("t3.h5"));
  EXPECT_EQ(r.meta("demo_4").seed, episode_seed(11, 4));
  EXPECT_NE(episode_seed(11, 4), episode_seed(12, 4));
  EXPECT_EQ(r.mask("valid").size(), 1u);  // round(0.2 * 7)
  EXPECT_EQ(r.info().env_json, kEnv);
}

TEST(DataCollect, OutputRules) {
  TempDir dir;
  const std::string out = dir.file("d.h5");
  EXPECT_NE(error_of([&] { collect_episodes(options(out, 0, 1), synthetic(), kEnv); }).find("--episodes must be >= 1"),
            std::string::npos);
  EXPECT_NE(error_of([&] { collect_episodes(options(dir.file("no/dir/d.h5"), 2, 1), synthetic(), kEnv); })
                .find("does not exist"),
            std::string::npos);
  collect_episodes(options(out, 2, 1), synthetic(), kEnv);
  const auto before = fs::last_write_time(out);
  EXPECT_NE(error_of([&] { collect_episodes(options(out, 2, 1), synthetic(), kEnv); }).find("already exists"),
            std::string::npos);
  EXPECT_EQ(fs::last_write_time(out), before);
  CollectOptions o = options(out, 3, 1);
  o.overwrite = true;
  collect_episodes(o, synthetic(), kEnv);
  EXPECT_EQ(DatasetReader(out).episodes().size(), 3u);

  if (::geteuid() != 0) {  // root ignores permissions
    const fs::path ro = dir.path / "ro";
    fs::create_directories(ro);
    fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec);
    EXPECT_NE(error_of([&] { collect_episodes(options((ro / "d.h5").string(), 2, 1), synthetic(), kEnv); })
                  .find("not writable"),
              std::string::npos);
  }
}

TEST(DataCollect, FailingEpisodeKeepsCompletePartsAndResumeFinishes) {
  TempDir dir;
  const std::string out = dir.file("d.h5");
  EpisodeSource failing = [](uint64_t seed, int64_t index, int) {
    if (index == 3) throw Error("simulator exploded at episode 3");
    return testing_support::synthetic_episode(seed, index);
  };
  EXPECT_NE(error_of([&] { collect_episodes(options(out, 6, 1), failing, kEnv); }).find("exploded"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  EXPECT_TRUE(fs::exists(dir.file("d.h5.parts/demo_2.h5")));
  EXPECT_FALSE(fs::exists(dir.file("d.h5.parts/demo_3.h5")));
  // without --resume the parts are not silently reused or destroyed
  EXPECT_NE(error_of([&] { collect_episodes(options(out, 6, 1), synthetic(), kEnv); }).find("--resume"),
            std::string::npos);
  // resuming with other settings is refused
  CollectOptions other = options(out, 6, 1);
  other.resume = true;
  other.seed = 12;
  EXPECT_NE(error_of([&] { collect_episodes(other, synthetic(), kEnv); }).find("other settings"), std::string::npos);
  CollectOptions o = options(out, 6, 2);
  o.resume = true;
  const CollectSummary s = collect_episodes(o, synthetic(), kEnv);
  EXPECT_EQ(s.resumed, 3);
  collect_episodes(options(dir.file("fresh.h5"), 6, 1), synthetic(), kEnv);
  expect_same_data(out, dir.file("fresh.h5"));
}

// Crash safety: SIGKILL at several moments of a run (once 1, 4 and 10 episodes are complete, so
// mid-way through writing the next; counted, not timed, so a loaded machine cannot make the kill
// land before the first episode); every time the final name holds nothing or a complete file, and
// the parts directory only complete episodes; --resume then completes the run.
TEST(DataCollect, KilledRunLeavesOnlyCompleteDataAndResumes) {
  TempDir dir;
  const std::string out = dir.file("d.h5");
  const int n = 30;
  auto complete_parts = [&]() {
    int k = 0;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir.file("d.h5.parts"), ec))
      if (e.path().extension() == ".h5") ++k;  // run.json, *.tmp of the episode being written
    return k;
  };
  for (int kill_after : {1, 4, 10}) {
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      CollectOptions o = options(out, n, 2);
      o.resume = true;
      try {
        collect_episodes(o, synthetic(20), kEnv);
      } catch (...) {
        ::_exit(3);
      }
      ::_exit(0);
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    int status = 0;
    bool exited = false;
    while (complete_parts() < kill_after && std::chrono::steady_clock::now() < deadline) {
      if (::waitpid(pid, &status, WNOHANG) == pid) {
        exited = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    if (!exited) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
    }
    if (fs::exists(out)) {
      validate_dataset(out);  // complete, or it would not be at the final name
      EXPECT_EQ(DatasetReader(out).episodes().size(), static_cast<size_t>(n));
      break;
    }
    ASSERT_TRUE(fs::exists(dir.file("d.h5.parts")));
    int complete = 0;
    for (const auto& e : fs::directory_iterator(dir.file("d.h5.parts"))) {
      const std::string name = e.path().filename().string();
      if (e.path().extension() != ".h5") continue;  // run.json, *.tmp of the episode being written
      const std::string group = name.substr(0, name.size() - 3);
      h5::File f = h5::File::open(e.path().string());
      EXPECT_TRUE(f.open_group(group).has_attr("num_samples")) << name;
      ++complete;
    }
    EXPECT_GE(complete, kill_after) << "killed once " << kill_after << " episodes were complete";
  }
  if (!fs::exists(out)) {
    CollectOptions o = options(out, n, 2);
    o.resume = true;
    const CollectSummary s = collect_episodes(o, synthetic(), kEnv);
    EXPECT_GT(s.resumed, 0);
  }
  collect_episodes(options(dir.file("fresh.h5"), n, 1), synthetic(), kEnv);
  expect_same_data(out, dir.file("fresh.h5"));
}
