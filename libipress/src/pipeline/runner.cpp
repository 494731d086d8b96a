// The resumable stage runner of `ipress pipeline` (pipeline/runner.h).
#include "ipress/pipeline/runner.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"
#include "ipress/base/interrupt.h"
#include "ipress/data/feature_cache.h"
#include "ipress/kernels/gemm.h"

namespace ipress::pipeline {
namespace {

std::string fnv1a64_text(const std::string& text) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}



/// The last lines of a child's log, for an error message.
std::string log_tail(const fs::path& log, size_t lines = 6) {
  std::ifstream f(log);
  std::vector<std::string> all;
  for (std::string line; std::getline(f, line);)
    if (!line.empty()) all.push_back(line);
  std::string out;
  for (size_t i = all.size() > lines ? all.size() - lines : 0; i < all.size(); ++i) out += "\n  " + all[i];
  return out;
}

/// The precision a stage runs at: its own, else the process's.
kernels::MatmulPrecision stage_precision(const Stage& s) {
  return s.matmul_precision.empty() ? kernels::matmul_precision() : kernels::parse_matmul_precision(s.matmul_precision);
}

/// The error of a child that exited with status rc, with its log's last lines.
std::string child_failure(int rc, const fs::path& log) {
  return "child process exited with status " + std::to_string(rc) + " (log " + log.string() + "):" + log_tail(log);
}

}  // namespace

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string settings_change(const std::string& recorded, const json& current) {
  const json old_json = json::parse(recorded, nullptr, /*allow_exceptions=*/false);
  if (old_json.is_discarded() || !old_json.is_object()) return "unreadable recorded settings";
  const json a = old_json.flatten(), b = current.flatten();
  auto name = [](const std::string& pointer) {
    std::string n = pointer.substr(1);
    std::replace(n.begin(), n.end(), '/', '.');
    return n;
  };
  std::vector<std::string> changes;
  for (const auto& [k, v] : a.items())
    if (!b.contains(k)) changes.push_back(name(k) + " " + v.dump() + " -> (none)");
    else if (b[k] != v) changes.push_back(name(k) + " " + v.dump() + " -> " + b[k].dump());
  for (const auto& [k, v] : b.items())
    if (!a.contains(k)) changes.push_back(name(k) + " (none) -> " + v.dump());
  std::string out;
  for (size_t i = 0; i < changes.size() && i < 3; ++i) out += (i ? ", " : "") + changes[i];
  if (changes.size() > 3) out += ", ...";
  return out;
}

/// Runs `executable args...` with stdout and stderr appended to log; returns its exit status
/// (128 + signal when killed). Thread-safe (posix_spawn, no library state touched).
namespace {
std::mutex g_children_mu;
std::set<pid_t> g_children;  // child processes running now
}  // namespace

void signal_children(int sig) {
  std::lock_guard<std::mutex> lock(g_children_mu);
  for (pid_t pid : g_children) ::kill(pid, sig);
}

std::vector<std::string> split_command_words(const std::string& text) {
  std::vector<std::string> words;
  std::string word;
  bool in_word = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == ' ' || c == '\t' || c == '\n') {
      if (in_word) words.push_back(word);
      word.clear();
      in_word = false;
    } else if (c == '\'' || c == '"') {
      size_t k = i + 1;
      for (; k < text.size() && text[k] != c; ++k) {
        if (c == '"' && text[k] == '\\' && k + 1 < text.size()) ++k;
        word += text[k];
      }
      if (k >= text.size()) throw Error("launcher: unterminated " + std::string(1, c) + " in: " + text);
      i = k;
      in_word = true;
    } else if (c == '\\' && i + 1 < text.size()) {
      word += text[++i];
      in_word = true;
    } else {
      word += c;
      in_word = true;
    }
  }
  if (in_word) words.push_back(word);
  return words;
}

int run_child(const std::string& executable, const std::vector<std::string>& args, const fs::path& log,
              const std::vector<std::string>& launcher) {
  std::vector<std::string> all = launcher;
  all.push_back(executable);
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&fa, STDOUT_FILENO, STDERR_FILENO);
  pid_t pid = 0;
  // a launcher is looked up in PATH (as a shell would), the executable is a path
  const int rc = launcher.empty() ? posix_spawn(&pid, executable.c_str(), &fa, nullptr, argv.data(), environ)
                                  : posix_spawnp(&pid, launcher.front().c_str(), &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) throw Error(all.front() + ": cannot start a child process (" + std::strerror(rc) + ")");
  {
    std::lock_guard<std::mutex> lock(g_children_mu);
    g_children.insert(pid);
  }
  int status = 0;
  int waited = 0;
  while ((waited = waitpid(pid, &status, 0)) < 0 && errno == EINTR) {
  }
  {
    std::lock_guard<std::mutex> lock(g_children_mu);
    g_children.erase(pid);
  }
  if (waited < 0) throw Error(executable + ": waitpid failed (" + std::strerror(errno) + ")");
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return WIFSIGNALED(status) ? 128 + WTERMSIG(status) : 1;
}

// A stage's record file name: its name with spaces as underscores ("train-policy_oracle_s2").
std::string stage_key(const std::string& name) {
  std::string k = name;
  std::replace(k.begin(), k.end(), ' ', '_');
  return k;
}

Runner::Runner(RunnerOptions options)
    : o_(std::move(options)), threads_(o_.threads > 0 ? o_.threads : 1), dir_(o_.out),
      records_(fs::path(o_.out) / ".pipeline") {}

void Runner::add(Stage s) { stages_.push_back(std::move(s)); }

// A stage to run: its record and how it starts.
struct Runner::Pending {
  size_t index;
  StageOutcome out;
  std::string fp;
  fs::path record;
  bool resume;
  std::string error;  // set by a failed run
};

// What one run() has done so far.
struct Runner::Invocation {
  std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
  PipelineSummary summary;
  std::set<std::string> ran;
  std::function<void(const PipelineSummary&)> on_progress;
  double elapsed() const { return seconds_since(t0); }
  static double seconds_since(std::chrono::steady_clock::time_point since) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
  }
};

PipelineSummary Runner::run(const std::function<void(const PipelineSummary&)>& on_progress) {
  Invocation inv;
  inv.on_progress = on_progress;
  inv.summary.report_dir = (dir_ / "report").string();
  inv.summary.run_json = (dir_ / "run.json").string();
  const int parallel = slots(stages_.size());
  for (size_t i = 0; i < stages_.size();) {
    // A group: the consecutive stages of one kind (none needs another's output). Its stages
    // that must run go through `parallel` child-process slots, the next starting when one ends.
    const bool grouped = parallel > 1 && stages_[i].command && !stages_[i].group.empty();
    size_t j = i + 1;
    while (grouped && j < stages_.size() && stages_[j].command && stages_[j].group == stages_[i].group) ++j;
    std::vector<Pending> todo;
    for (size_t k = i; k < j; ++k) {
      Pending pd;
      if (prepare(inv, k, &pd)) todo.push_back(std::move(pd));
    }
    i = j;
    if (!o_.launcher.empty()) {
      // through the launcher, one stage at a time; the report and the like in this process
      for (Pending& pd : todo) {
        std::vector<Pending> one;
        one.push_back(std::move(pd));
        if (stages_[one.front().index].command) run_children(inv, one, 1);
        else run_here(inv, one.front());
      }
    } else if (todo.size() == 1 && j == todo.front().index + 1 && runs_beside(todo.front().index, j)) {
      // the next stage needs none of this one's outputs: it runs beside it as a child
      Pending next;
      if (prepare(inv, j, &next)) run_beside(inv, todo.front(), next);
      else run_here(inv, todo.front());
      i = j + 1;
    } else if (todo.size() == 1) {
      run_here(inv, todo.front());  // alone: in this process with all threads
    } else if (!todo.empty()) {
      run_children(inv, todo, slots(todo.size()));
    }
  }
  inv.summary.seconds = inv.elapsed();
  return inv.summary;
}

int Runner::slots(size_t todo) const {
  const int parallel = o_.executable.empty() || !o_.launcher.empty() ? 1 : o_.parallel > 0 ? o_.parallel : threads_;
  return std::max(1, std::min<int>(parallel, static_cast<int>(todo)));
}

std::vector<PlannedStage> Runner::plan() {
  std::vector<PlannedStage> out;
  std::set<std::string> would_run;
  std::vector<std::string> group_of;
  for (const Stage& s : stages_) {
    PlannedStage p;
    p.name = s.name;
    const std::string fp = fingerprint(s);
    const StageRecord rec = read_record(records_ / (s.key + ".json"));
    p.reason = up_to_date(s, rec, fp, would_run);
    p.action = p.reason.empty() ? "skip"
               : rec.state == "started" && rec.fingerprint == fp && s.can_resume && s.can_resume() ? "resume"
                                                                                                  : "run";
    if (!p.reason.empty()) would_run.insert(s.name);
    out.push_back(p);
    group_of.push_back(s.command && !s.group.empty() && slots(stages_.size()) > 1 ? s.group : "");
  }
  // Each stage's command at the threads it would get: a group's stages to run share the threads
  // between their child slots (run_children), a stage alone has them all.
  for (size_t i = 0; i < stages_.size();) {
    size_t j = i + 1;
    while (!group_of[i].empty() && j < stages_.size() && group_of[j] == group_of[i]) ++j;
    size_t todo = 0;
    for (size_t k = i; k < j; ++k) todo += out[k].action != "skip";
    const int each = todo > 1 ? std::max(1, threads_ / slots(todo)) : threads_;
    for (size_t k = i; k < j; ++k)
      if (stages_[k].command) {
        const bool resume = out[k].action == "resume";
        out[k].command = stages_[k].command(resume, each);
        out[k].launcher = o_.launcher;
        out[k].process_options = process_words(stages_[k]);
        out[k].options = stages_[k].options(resume, each).dump();
      }
    i = j;
  }
  return out;
}

bool Runner::prepare(Invocation& inv, size_t i, Pending* pending) {
  Stage& s = stages_[i];
  StageOutcome out;
  out.name = s.name;
  for (const auto& p : s.outputs) out.outputs.push_back(p.string());
  std::printf("\n== [%zu/%zu] %s -> %s\n", i + 1, stages_.size(), s.name.c_str(), rel(s.outputs.front()).c_str());
  std::fflush(stdout);
  const std::string fp = fingerprint(s);
  const fs::path record = records_ / (s.key + ".json");
  const StageRecord rec = read_record(record);
  const std::string reason = up_to_date(s, rec, fp, inv.ran);
  if (reason.empty()) {
    out.status = "skipped";
    std::printf("   skipped: up to date (fingerprint %s)\n", fp.c_str());
    std::fflush(stdout);
    inv.summary.stages.push_back(out);
    inv.on_progress(inv.summary);
    return false;
  }
  out.reason = reason;
  const bool resume = rec.state == "started" && rec.fingerprint == fp && s.can_resume && s.can_resume();
  std::printf("   running: %s%s\n", reason.c_str(), resume ? " (resuming the interrupted attempt)" : "");
  std::fflush(stdout);
  std::error_code ec;
  if (!resume) {
    for (const auto& p : s.outputs) fs::remove_all(p, ec);
    for (const auto& p : s.partial) fs::remove_all(p, ec);
  }
  fs::create_directories(records_, ec);
  write_text_atomic(record, json{{"stage", s.name}, {"state", "started"}, {"fingerprint", fp}, {"settings", s.settings},
                                 {"matmul_precision", kernels::to_string(stage_precision(s))}}.dump(2));
  *pending = Pending{i, out, fp, record, resume, ""};
  return true;
}

bool Runner::finish(Invocation& inv, Pending& pd, double seconds) {
  Stage& s = stages_[pd.index];
  if (pd.error.empty()) {
    try {
      s.validate();
    } catch (const std::exception& e) {
      pd.error = e.what();
    }
  }
  pd.out.seconds = seconds;
  if (!pd.error.empty()) {
    pd.out.status = "failed";
    inv.summary.stages.push_back(pd.out);
    inv.summary.seconds = inv.elapsed();
    inv.on_progress(inv.summary);
    return false;
  }
  pd.out.status = "ran";
  inv.ran.insert(s.name);
  for (const auto& p : s.outputs) hashes_.erase(p.string());
  json done = {{"stage", s.name},       {"state", "done"},           {"fingerprint", pd.fp},
               {"settings", s.settings}, {"seconds", seconds},         {"finished_utc", utc_now()},
               {"matmul_precision", kernels::to_string(stage_precision(s))}};
  json inputs = json::object();
  for (const auto& p : s.inputs) inputs[rel(p)] = content_hash(p);
  done["inputs"] = inputs;
  write_text_atomic(pd.record, done.dump(2));
  std::printf("   %s done in %.1f s\n", s.name.c_str(), seconds);
  std::fflush(stdout);
  inv.summary.stages.push_back(pd.out);
  inv.summary.seconds = inv.elapsed();
  inv.on_progress(inv.summary);
  return true;
}

void Runner::stopped(Invocation& inv, Pending& pd, const std::string& why) {
  pd.out.status = "stopped";
  inv.summary.stages.push_back(pd.out);
  inv.summary.seconds = inv.elapsed();
  inv.on_progress(inv.summary);
  throw Interrupted("pipeline stage '" + stages_[pd.index].name + "' " + why +
                    "\n(run the same command again: the run resumes from this stage)");
}

void Runner::fail(const Pending& pd) const {
  throw Error("pipeline stage '" + stages_[pd.index].name + "' failed: " + pd.error +
              "\n(the run resumes from this stage: run the same command again)");
}

void Runner::run_here(Invocation& inv, Pending& pd) {
  const auto ts = std::chrono::steady_clock::now();
  try {
    const kernels::MatmulPrecisionScope precision(stage_precision(stages_[pd.index]));
    stages_[pd.index].run(pd.resume);
  } catch (const Interrupted& e) {
    stopped(inv, pd, e.what());
  } catch (const std::exception& e) {
    pd.error = e.what();
  }
  if (!finish(inv, pd, Invocation::seconds_since(ts))) fail(pd);
}

bool Runner::runs_beside(size_t current, size_t next) const {
  if (next >= stages_.size() || slots(2) < 2) return false;
  const Stage& a = stages_[current];
  const Stage& b = stages_[next];
  return b.beside_previous && b.command && b.group.empty() &&
         std::find(b.after.begin(), b.after.end(), a.name) == b.after.end();
}

void Runner::run_beside(Invocation& inv, Pending& here, Pending& child) {
  Stage& c = stages_[child.index];
  const std::vector<std::string> args = child_args(c, child.resume, threads_);
  std::printf("\n   running %s beside %s, with %d thread%s (its output in %s)\n", c.name.c_str(),
              stages_[here.index].name.c_str(), threads_, threads_ == 1 ? "" : "s", rel(c.child_log).c_str());
  std::fflush(stdout);
  double child_seconds = 0;
  std::thread worker([&] {
    const auto ts = std::chrono::steady_clock::now();
    try {
      const int rc = run_child(o_.executable, args, c.child_log, o_.launcher);
      if (rc != 0) child.error = child_failure(rc, c.child_log);
    } catch (const std::exception& e) {
      child.error = e.what();
    }
    child_seconds = Invocation::seconds_since(ts);
  });
  // This process's stage; if it stops or fails, the child is asked to stop too (SIGTERM: it saves
  // what it can) and waited for, and its record stays "started" for the next run.
  const auto ts = std::chrono::steady_clock::now();
  std::string stop;
  try {
    const kernels::MatmulPrecisionScope precision(stage_precision(stages_[here.index]));
    stages_[here.index].run(here.resume);
  } catch (const Interrupted& e) {
    stop = e.what();
  } catch (const std::exception& e) {
    here.error = e.what();
  }
  const double seconds = Invocation::seconds_since(ts);
  if (!stop.empty() || !here.error.empty()) signal_children(SIGTERM);
  worker.join();
  if (!stop.empty()) stopped(inv, here, stop);
  if (!finish(inv, here, seconds)) fail(here);
  if (stop_requested()) stopped(inv, child, "stopped by a signal");
  if (!finish(inv, child, child_seconds)) fail(child);
}

void Runner::run_children(Invocation& inv, std::vector<Pending>& todo, int slots) {
  const size_t first_outcome = inv.summary.stages.size();
  const int each = std::max(1, threads_ / slots);
  std::printf("\n   running %zu stages, %d at a time, %d thread%s each (the output of each in <output>.stdout.log)\n",
              todo.size(), slots, each, each == 1 ? "" : "s");
  std::fflush(stdout);
  std::mutex mu;
  std::condition_variable cv;
  std::vector<size_t> ended;
  std::vector<double> seconds(todo.size(), 0.0);
  std::vector<std::thread> workers(todo.size());
  size_t next = 0;
  int active = 0;
  const Pending* failed = nullptr;
  auto start = [&](size_t w) {
    Stage& s = stages_[todo[w].index];
    const std::vector<std::string> args = child_args(s, todo[w].resume, each);
    std::printf("   started %s\n", s.name.c_str());
    std::fflush(stdout);
    ++active;
    workers[w] = std::thread([&, w, args] {
      const auto ts = std::chrono::steady_clock::now();
      const fs::path& log = stages_[todo[w].index].child_log;
      std::string error;
      try {
        const int rc = run_child(o_.executable, args, log, o_.launcher);
        if (rc != 0) error = child_failure(rc, log);
      } catch (const std::exception& e) {
        error = e.what();
      }
      std::lock_guard<std::mutex> lock(mu);
      todo[w].error = error;
      seconds[w] = Invocation::seconds_since(ts);
      ended.push_back(w);
      cv.notify_one();
    });
  };
  while (next < todo.size() && active < slots) start(next++);
  bool forwarded = false;
  while (active > 0) {
    std::vector<size_t> done;
    {
      std::unique_lock<std::mutex> lock(mu);
      cv.wait_for(lock, std::chrono::milliseconds(200), [&] { return !ended.empty(); });
      done.swap(ended);
    }
    // A SIGTERM to the pipeline alone is passed on (Ctrl-C reaches the children's process group
    // itself); each child saves what it can and stops.
    if (stop_requested() && !forwarded) {
      if (stop_signal() == SIGTERM) signal_children(SIGTERM);
      forwarded = true;
    }
    for (size_t w : done) {
      workers[w].join();
      --active;
      if (!finish(inv, todo[w], seconds[w]) && !failed) failed = &todo[w];
    }
    // After a failure no new stage starts (those not started run on the next attempt).
    while (!failed && next < todo.size() && active < slots) start(next++);
  }
  // The outcomes in stage order, as for stages run one after another.
  auto order = [&](const StageOutcome& a) {
    for (size_t k = 0; k < stages_.size(); ++k)
      if (stages_[k].name == a.name) return k;
    return stages_.size();
  };
  std::stable_sort(inv.summary.stages.begin() + static_cast<std::ptrdiff_t>(first_outcome), inv.summary.stages.end(),
                   [&](const StageOutcome& a, const StageOutcome& b) { return order(a) < order(b); });
  if (stop_requested())
    throw Interrupted("pipeline: stopped by a signal while " + std::to_string(todo.size()) + " stages ran as children" +
                      "\n(run the same command again: the run resumes the stages that did not finish)");
  if (failed) fail(*failed);
}

std::vector<std::string> Runner::process_words(const Stage& s) {
  if (s.matmul_precision.empty()) return {};
  return {"--matmul-precision", kernels::to_string(stage_precision(s))};
}

std::vector<std::string> Runner::child_args(const Stage& s, bool resume, int threads) {
  std::vector<std::string> args = process_words(s);
  const std::vector<std::string> command = s.command(resume, threads);
  args.insert(args.end(), command.begin(), command.end());
  return args;
}

std::string Runner::rel(const fs::path& p) const {
  std::error_code ec;
  const fs::path r = fs::relative(p, dir_, ec);
  return ec || r.empty() ? p.string() : r.string();
}

std::string Runner::content_hash(const fs::path& p) {
  auto it = hashes_.find(p.string());
  if (it != hashes_.end()) return it->second;
  std::error_code ec;
  const std::string h = fs::is_regular_file(p, ec) ? data::file_content_hash(p.string()) : std::string("missing");
  hashes_[p.string()] = h;
  return h;
}

std::string Runner::fingerprint(const Stage& s) {
  std::string text = s.settings.dump();
  // Outputs made with bfloat16 products differ from float32 ones: a run continued at another
  // precision redoes its stages. (Only kMedium adds to the text, so float32 records made
  // before the switch existed stay valid.)
  const kernels::MatmulPrecision precision = stage_precision(s);
  if (precision != kernels::MatmulPrecision::kHighest)
    text += std::string("\nmatmul_precision ") + kernels::to_string(precision);
  for (const auto& p : s.inputs) text += "\n" + rel(p) + " " + content_hash(p);
  return fnv1a64_text(text);
}

StageRecord Runner::read_record(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  if (!f) return {};
  std::ostringstream text;
  text << f.rdbuf();
  return parse_stage_record(text.str());
}

/// "" when the stage can be skipped, else why it must run.
std::string Runner::up_to_date(const Stage& s, const StageRecord& rec, const std::string& fp,
                              const std::set<std::string>& ran) {
  std::error_code ec;
  for (const auto& p : s.outputs)
    if (!fs::exists(p, ec)) return "no output " + rel(p);
  for (const auto& a : s.after)
    if (ran.count(a)) return "input stage '" + a + "' re-ran";
  if (rec.state != "done") return "no completion record (interrupted or made outside the pipeline)";
  if (rec.fingerprint != fp) {
    if (!rec.settings.empty() && rec.settings != s.settings.dump())
      return "settings changed (" + settings_change(rec.settings, s.settings) + ")";
    if (const std::string now = kernels::to_string(stage_precision(s)); rec.matmul_precision != now)
      return "matmul precision " + rec.matmul_precision + " -> " + now;
    return "inputs changed";
  }
  try {
    s.validate();
  } catch (const std::exception& e) {
    return std::string("output does not validate: ") + e.what();
  }
  return "";
}

StageRecord parse_stage_record(const std::string& text) {
  const json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return {};
  auto text_of = [&](const char* key) {
    const auto it = j.find(key);
    return it != j.end() && it->is_string() ? it->get<std::string>() : std::string();
  };
  StageRecord r;
  r.state = text_of("state");
  r.fingerprint = text_of("fingerprint");
  if (const std::string precision = text_of("matmul_precision"); !precision.empty()) r.matmul_precision = precision;
  // (parse rejects invalid UTF-8, so dump() cannot throw; replace keeps it so if that changes)
  if (const auto it = j.find("settings"); it != j.end()) r.settings = it->dump(-1, ' ', false, json::error_handler_t::replace);
  return r;
}

}  // namespace ipress::pipeline
