// pipeline/runner.h on fake stages that write small text files: a second run skips everything;
// a changed input reruns its stage and the stages after it; changed settings, a missing output and
// an output that no longer validates rerun the stage; a failing stage stops the run with its name,
// and the next run resumes it (run(resume = true) when its partial work survived) after skipping
// the stages before it; child-process slots run a group's stages at once and report them in order,
// and a failing child names its log.
#include "ipress/pipeline/runner.h"

#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include "ipress/base/error.h"
#include "ipress/kernels/gemm.h"
#include "support/error_of.h"
#include "support/temp_dir.h"

using namespace ipress;
using namespace ipress::pipeline;
using ipress::testing::error_of;
using ipress::testing::TempDir;

namespace {

std::string read(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

// Three stages: a <- input.txt, b <- a (after a), c <- settings only. Each run appends its name to
// `log` and writes its output from its inputs; `fail` makes a stage throw (once, if `once`).
struct Fake {
  fs::path dir;
  std::string log;
  std::map<std::string, int> fail;  // stage -> number of failures left
  std::map<std::string, bool> resumed;
  json c_settings = {{"size", 1}};
  std::string c_precision;  // stage c's own matmul precision ("": the process's)
  bool b_valid = true;

  Runner runner() {
    RunnerOptions o;
    o.out = dir.string();
    Runner r(o);
    auto stage = [&](const std::string& name, std::vector<fs::path> inputs, std::vector<std::string> after, json settings,
                     std::function<void()> make) {
      Stage s;
      s.name = s.key = name;
      s.outputs = {dir / (name + ".out")};
      s.inputs = std::move(inputs);
      s.after = std::move(after);
      s.settings = std::move(settings);
      s.partial = {dir / (name + ".partial")};
      s.can_resume = [this, name] { return fs::exists(dir / (name + ".partial")); };
      s.run = [this, name, make](bool resume) {
        log += name + (resume ? "(resume) " : " ");
        resumed[name] = resume;
        write(dir / (name + ".partial"), "half");
        if (fail[name] > 0) {
          --fail[name];
          throw Error(name + " exploded");
        }
        make();
        fs::remove(dir / (name + ".partial"));
      };
      if (name == "c") s.matmul_precision = c_precision;
      s.validate = [this, name] {
        if (!fs::exists(dir / (name + ".out"))) throw Error(name + ".out missing");
        if (name == "b" && !b_valid) throw Error("b.out is not valid");
      };
      r.add(std::move(s));
    };
    stage("a", {dir / "input.txt"}, {}, json{{"k", "a"}}, [this] { write(dir / "a.out", "A(" + read(dir / "input.txt") + ")"); });
    stage("b", {dir / "a.out"}, {"a"}, json{{"k", "b"}}, [this] { write(dir / "b.out", "B(" + read(dir / "a.out") + ")"); });
    stage("c", {}, {}, c_settings, [this] {
      write(dir / "c.out", "C" + c_settings.dump() + " at " + kernels::to_string(kernels::matmul_precision()));
    });
    return r;
  }

  std::vector<std::string> statuses(const PipelineSummary& s) {
    std::vector<std::string> v;
    for (const auto& st : s.stages) v.push_back(st.name + ":" + st.status);
    return v;
  }

  PipelineSummary run() {
    log.clear();
    Runner r = runner();
    return r.run([](const PipelineSummary&) {});
  }
};

using V = std::vector<std::string>;

// A runner of 2 threads whose child processes are /bin/sh, two at a time.
Runner sh_runner(const fs::path& dir) {
  RunnerOptions o;
  o.out = dir.string();
  o.threads = 2;
  o.executable = "/bin/sh";
  o.parallel = 2;
  return Runner(o);
}

}  // namespace

TEST(PipelineRunner, SkipsWhatIsUpToDateAndRerunsWhatIsStale) {
  TempDir tmp;
  Fake f;
  f.dir = tmp.file("run");
  fs::create_directories(f.dir);
  write(f.dir / "input.txt", "1");
  EXPECT_EQ(f.statuses(f.run()), (V{"a:ran", "b:ran", "c:ran"}));
  EXPECT_EQ(read(f.dir / "b.out"), "B(A(1))");
  EXPECT_EQ(f.statuses(f.run()), (V{"a:skipped", "b:skipped", "c:skipped"}));
  EXPECT_EQ(f.log, "");

  write(f.dir / "input.txt", "2");  // a's input changed: a reruns, and b after it
  const PipelineSummary s = f.run();
  EXPECT_EQ(f.statuses(s), (V{"a:ran", "b:ran", "c:skipped"}));
  EXPECT_EQ(s.stages[0].reason, "inputs changed");
  EXPECT_EQ(s.stages[1].reason, "input stage 'a' re-ran");
  EXPECT_EQ(read(f.dir / "b.out"), "B(A(2))");

  f.c_settings = {{"size", 2}};  // settings changed
  const PipelineSummary s2 = f.run();
  EXPECT_EQ(f.statuses(s2), (V{"a:skipped", "b:skipped", "c:ran"}));
  EXPECT_EQ(s2.stages[2].reason, "settings changed (size 1 -> 2)");
  EXPECT_EQ(read(f.dir / "c.out"), R"(C{"size":2} at highest)");

  // A stage's own precision: it runs under it (the process's is restored after), is re-run when
  // it changes, saying so, and is up to date at it afterwards.
  f.c_precision = "medium";
  const PipelineSummary s3 = f.run();
  EXPECT_EQ(f.statuses(s3), (V{"a:skipped", "b:skipped", "c:ran"}));
  EXPECT_EQ(s3.stages[2].reason, "matmul precision highest -> medium");
  EXPECT_EQ(read(f.dir / "c.out"), R"(C{"size":2} at medium)");
  EXPECT_EQ(kernels::matmul_precision(), kernels::MatmulPrecision::kHighest);
  EXPECT_EQ(f.statuses(f.run()), (V{"a:skipped", "b:skipped", "c:skipped"}));
  f.c_precision = "";
  EXPECT_EQ(f.run().stages[2].reason, "matmul precision medium -> highest");

  fs::remove(f.dir / "a.out");  // a missing output: a reruns, so does b
  EXPECT_EQ(f.statuses(f.run()), (V{"a:ran", "b:ran", "c:skipped"}));

  f.b_valid = false;  // an output that no longer validates: rerun (and then fails validation)
  const std::string msg = error_of([&] { f.run(); });
  EXPECT_NE(msg.find("pipeline stage 'b' failed: b.out is not valid"), std::string::npos) << msg;
  f.b_valid = true;
  EXPECT_EQ(f.statuses(f.run()), (V{"a:skipped", "b:ran", "c:skipped"}));
}

TEST(PipelineRunner, AFailedStageStopsTheRunAndTheNextRunResumesIt) {
  TempDir tmp;
  Fake f;
  f.dir = tmp.file("run");
  fs::create_directories(f.dir);
  write(f.dir / "input.txt", "1");
  f.fail["b"] = 1;
  const std::string msg = error_of([&] { f.run(); });
  EXPECT_NE(msg.find("pipeline stage 'b' failed: b exploded"), std::string::npos) << msg;
  EXPECT_NE(msg.find("run the same command again"), std::string::npos) << msg;
  EXPECT_EQ(f.log, "a b ");  // c never started
  EXPECT_FALSE(fs::exists(f.dir / "c.out"));
  EXPECT_TRUE(fs::exists(f.dir / "b.partial"));
  // the next run skips a and resumes b's interrupted attempt (same fingerprint, partial work kept)
  const PipelineSummary s = f.run();
  EXPECT_EQ(f.statuses(s), (V{"a:skipped", "b:ran", "c:ran"}));
  EXPECT_EQ(f.log, "b(resume) c ");
  EXPECT_EQ(read(f.dir / "b.out"), "B(A(1))");

  // partial work of an attempt with another fingerprint is removed, not resumed
  f.fail["b"] = 1;
  write(f.dir / "input.txt", "2");
  EXPECT_NE(error_of([&] { f.run(); }), "");
  write(f.dir / "input.txt", "3");
  f.run();
  EXPECT_FALSE(f.resumed["b"]);
  EXPECT_EQ(read(f.dir / "b.out"), "B(A(3))");
}

TEST(PipelineRunner, ChildSlotsRunAGroupAtOnceAndReportInStageOrder) {
  TempDir tmp;
  const fs::path dir = tmp.file("run");
  fs::create_directories(dir);
  auto make = [&](int fail_at) {
    Runner r = sh_runner(dir);
    for (int k = 0; k < 3; ++k) {
      const std::string name = "job " + std::to_string(k);
      Stage s;
      s.name = name;
      s.key = stage_key(name);
      s.outputs = {dir / ("job" + std::to_string(k) + ".out")};
      s.settings = json{{"k", k}};
      s.group = "jobs";
      s.child_log = dir / ("job" + std::to_string(k) + ".log");
      const fs::path out = s.outputs.front();
      s.run = [](bool) { FAIL() << "a grouped stage runs as a child"; };
      // k = 0 sleeps, so a later job ends first: outcomes must still come in stage order
      s.command = [out, k, fail_at](bool, int threads) {
        const std::string body = k == fail_at ? "echo broken >&2; exit 3"
                                              : (k == 0 ? "sleep 0.3; " : "") + std::string("echo threads=") +
                                                    std::to_string(threads) + " > '" + out.string() + "'";
        return std::vector<std::string>{"-c", body};
      };
      s.options = [k](bool, int threads) { return json{{"k", k}, {"threads", threads}}; };
      s.validate = [out] {
        if (!fs::exists(out)) throw Error(out.string() + " missing");
      };
      r.add(std::move(s));
    }
    return r;
  };
  Runner r = make(-1);
  const PipelineSummary s = r.run([](const PipelineSummary&) {});
  ASSERT_EQ(s.stages.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(s.stages[size_t(k)].name, "job " + std::to_string(k));
    EXPECT_EQ(s.stages[size_t(k)].status, "ran");
    EXPECT_EQ(read(dir / ("job" + std::to_string(k) + ".out")), "threads=1\n");  // 2 threads over 2 slots
  }
  EXPECT_TRUE(fs::exists(dir / ".pipeline" / "job_0.json"));
  // a failing child: the error names the stage, the status and the log's last lines (two stages
  // to run, so that they go through the child slots)
  fs::remove(dir / "job1.out");
  fs::remove(dir / "job2.out");
  Runner bad = make(1);
  const std::string msg = error_of([&] { bad.run([](const PipelineSummary&) {}); });
  EXPECT_NE(msg.find("pipeline stage 'job 1' failed: child process exited with status 3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("broken"), std::string::npos) << msg;
  EXPECT_NE(msg.find("job1.log"), std::string::npos) << msg;
}

// Stage::beside_previous: a stage that does not need the one before it runs as a child process
// beside it, with all threads; both finish in stage order; a failing child names its log and
// the next run redoes it alone; one that depends on the stage before it waits for it.
TEST(PipelineRunner, AStageBesideThePreviousOneRunsAtTheSameTime) {
  TempDir tmp;
  const fs::path dir = tmp.file("run");
  fs::create_directories(dir);
  auto make = [&](bool child_fails, bool child_depends) {
    Runner r = sh_runner(dir);
    Stage a;
    a.name = a.key = "here";
    a.outputs = {dir / "here.out"};
    a.settings = json{{"k", "here"}};
    // in this process: waits (up to 3 s) for the child's marker, which it sees only if they overlap
    a.run = [dir](bool) {
      bool seen = false;
      for (int t = 0; t < 300 && !seen; ++t) {
        seen = fs::exists(dir / "child.started");
        if (!seen) std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      write(dir / "here.out", seen ? "overlapped" : "alone");
    };
    a.validate = [dir] {
      if (!fs::exists(dir / "here.out")) throw Error("here.out missing");
    };
    r.add(std::move(a));
    Stage b;
    b.name = b.key = "beside";
    b.outputs = {dir / "beside.out"};
    b.settings = json{{"k", "beside"}};
    b.beside_previous = true;
    if (child_depends) b.after = {"here"};
    b.child_log = dir / "beside.log";
    const fs::path out = b.outputs.front(), marker = dir / "child.started";
    b.run = [out](bool) { write(out, "in process"); };
    b.command = [out, marker, child_fails](bool, int threads) {
      const std::string body = "touch '" + marker.string() + "'; sleep 0.2; " +
                               (child_fails ? std::string("echo kaputt >&2; exit 4")
                                            : "echo threads=" + std::to_string(threads) + " > '" + out.string() + "'");
      return std::vector<std::string>{"-c", body};
    };
    b.options = [](bool, int threads) { return json{{"threads", threads}}; };
    b.validate = [out] {
      if (!fs::exists(out)) throw Error(out.string() + " missing");
    };
    r.add(std::move(b));
    return r;
  };
  Runner r = make(false, false);
  const PipelineSummary s = r.run([](const PipelineSummary&) {});
  ASSERT_EQ(s.stages.size(), 2u);
  EXPECT_EQ(s.stages[0].name + ":" + s.stages[0].status, "here:ran");
  EXPECT_EQ(s.stages[1].name + ":" + s.stages[1].status, "beside:ran");
  EXPECT_EQ(read(dir / "here.out"), "overlapped");
  EXPECT_EQ(read(dir / "beside.out"), "threads=2\n");  // all threads, as when alone

  // The child fails: the error names it and its log; the next run redoes the child alone.
  fs::remove(dir / "here.out");
  fs::remove(dir / "beside.out");
  fs::remove(dir / "child.started");
  Runner bad = make(true, false);
  const std::string msg = error_of([&] { bad.run([](const PipelineSummary&) {}); });
  EXPECT_NE(msg.find("pipeline stage 'beside' failed: child process exited with status 4"), std::string::npos) << msg;
  EXPECT_NE(msg.find("kaputt"), std::string::npos) << msg;
  Runner again = make(false, false);
  const PipelineSummary s2 = again.run([](const PipelineSummary&) {});
  EXPECT_EQ(s2.stages[0].status, "skipped");
  EXPECT_EQ(s2.stages[1].status, "ran");
  EXPECT_EQ(read(dir / "beside.out"), "in process");  // alone, so in this process

  // A stage that needs the one before it does not start beside it.
  fs::remove(dir / "here.out");
  fs::remove(dir / "child.started");
  Runner dependent = make(false, true);
  const PipelineSummary s3 = dependent.run([](const PipelineSummary&) {});
  EXPECT_EQ(read(dir / "here.out"), "alone");
  EXPECT_EQ(s3.stages[1].status, "ran");
}
