// The crash-safe, resumable episode file writer (data/episode_store.h).
#include "ipress/data/episode_store.h"

#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ipress/base/atomic_file.h"
#include "ipress/base/dist.h"
#include "ipress/base/error.h"
#include "ipress/base/worker_pool.h"

namespace fs = std::filesystem;

namespace ipress::data {
namespace {

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A complete part holds the episode group with its attributes; a part that does not open is redone.
bool part_is_complete(const std::string& part, const std::string& name) {
  try {
    h5::File f = h5::File::open(part);
    return f.is_group(name) && f.open_group(name).has_attr("num_samples");
  } catch (const Error&) {
    return false;
  }
}

void check_output_location(const fs::path& out) {
  fs::path dir = out.parent_path();
  if (dir.empty()) dir = ".";
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw Error(out.string() + ": output directory " + dir.string() + " does not exist");
  if (::access(dir.c_str(), W_OK) != 0) throw Error(out.string() + ": output directory " + dir.string() + " is not writable");
}

// The run_identity attribute of a finished file ("" when unreadable or absent).
std::string identity_of(const std::string& path) {
  try {
    h5::File f = h5::File::open(path);
    if (!f.is_group("data")) return "";
    const h5::Group d = f.open_group("data");
    return d.has_attr("run_identity") ? d.attr_string("run_identity") : "";
  } catch (const Error&) {
    return "";
  }
}

}  // namespace

std::string EpisodeStore::parts_dir(const std::string& out) { return out + ".parts"; }

EpisodeStore::EpisodeStore(const EpisodeStoreOptions& o) : options_(o), parts_(parts_dir(o.out)) {
  if (o.out.empty()) throw Error(o.what + ": --out is required");
  if (o.episodes < 1) throw Error(o.what + ": at least one episode is needed, got " + std::to_string(o.episodes));
  // The run's identity, in a canonical form (resuming must not mix episodes of different settings).
  nlohmann::json run;
  try {
    run = nlohmann::json::parse(o.identity_json);
  } catch (const nlohmann::json::exception& e) {
    throw Error(o.what + ": the run's identity is not JSON: " + e.what());
  }
  const std::string run_text = run.dump(2);
  identity_ = run_text;
  std::error_code ec;
  const bool exists = fs::exists(o.out, ec);
  if (exists && o.resume && identity_of(o.out) == run_text) {
    lock_ = std::make_unique<OutputLock>(o.out, o.what);
    complete_ = true;
    resumed_ = o.episodes;
    return;
  }
  if (exists && !o.overwrite)
    throw Error(o.out + (o.resume ? ": already exists, made with other settings (pass --overwrite to replace it)"
                                  : ": already exists (pass --overwrite to replace it)"));
  check_output_location(o.out);
  lock_ = std::make_unique<OutputLock>(o.out, o.what);

  const fs::path run_file = fs::path(parts_) / "run.json";
  if (fs::exists(parts_, ec)) {
    if (o.resume) {
      if (!fs::exists(run_file, ec) || read_text(run_file) != run_text)
        throw Error(parts_ + ": these parts belong to a run with other settings; resume with the same settings or "
                             "pass --overwrite to start over");
    } else if (o.overwrite) {
      fs::remove_all(parts_, ec);
      if (ec) throw Error(parts_ + ": cannot remove: " + ec.message());
    } else {
      throw Error(parts_ + ": parts of an interrupted run exist; pass --resume to continue it or --overwrite to "
                           "start over");
    }
  }
  if (!fs::exists(parts_, ec)) {
    fs::create_directories(parts_, ec);
    if (ec) throw Error(parts_ + ": cannot create: " + ec.message());
    write_text_atomic(run_file, run_text);
  }
  // leftovers of episodes that were being written when the last run died
  for (const auto& entry : fs::directory_iterator(parts_))
    if (entry.path().extension() == ".tmp") fs::remove(entry.path(), ec);

  for (int64_t i = 0; i < o.episodes; ++i) {
    if (o.resume && part_is_complete(part_path(i), episode_name(o.kind, i)))
      ++resumed_;
    else
      todo_.push_back(i);
  }
}

std::string EpisodeStore::part_path(int64_t i) const {
  return (fs::path(parts_) / (episode_name(options_.kind, i) + ".h5")).string();
}

void EpisodeStore::visit_existing(const std::function<void(int64_t, const h5::Group&)>& visit) const {
  h5::File f = h5::File::open(options_.out);
  const h5::Group group = f.open_group("data");
  for (int64_t i = 0; i < options_.episodes; ++i) visit(i, group.open_group(episode_name(options_.kind, i)));
}

namespace {
// One episode as a part file at path (what write() commits and encode_part() sends).
void write_part_file(const std::string& path, EpisodeKind kind, int64_t index, const EpisodeRecord& record,
                     const std::function<void(h5::Group&)>& annotate) {
  h5::File f = h5::File::create(path);
  h5::Group g = write_episode(f, episode_name(kind, index), record);
  if (annotate) annotate(g);
  f.close();
}
}  // namespace

void EpisodeStore::write(int64_t index, const EpisodeRecord& record, const std::function<void(h5::Group&)>& annotate) const {
  if (index < 0 || index >= options_.episodes)
    throw Error(options_.what + ": episode " + std::to_string(index) + " outside 0.." + std::to_string(options_.episodes - 1));
  AtomicOutput part(part_path(index), options_.what);
  write_part_file(part.tmp().string(), options_.kind, index, record, annotate);
  part.commit();
}

void EpisodeStore::assemble(DatasetInfo info, const std::function<void(int64_t, const h5::Group&)>& visit,
                            const std::function<void(h5::File&, const DatasetInfo&, const std::vector<std::string>&)>& finish) {
  info.kind = options_.kind;
  std::vector<std::string> names;
  AtomicOutput out(options_.out, options_.what);
  {
    h5::File f = h5::File::create(out.tmp().string());
    h5::Group group = f.create_group("data");
    for (int64_t i = 0; i < options_.episodes; ++i) {
      const std::string name = episode_name(options_.kind, i);
      const std::string part = part_path(i);
      if (!part_is_complete(part, name)) throw Error(options_.what + ": " + part + ": missing or incomplete part");
      h5::File pf = h5::File::open(part);
      group.copy_from(pf, name, name);
      const h5::Group g = group.open_group(name);
      if (i == 0) {
        info.control_rate_hz = g.attr_double("control_rate_hz");
        info.mic_rate_hz = g.open_dataset("audio/mic").attr_double("rate_hz");
        info.ft_rate_hz = g.open_dataset("ft/wrench").attr_double("rate_hz");
      }
      if (visit) visit(i, g);
      names.push_back(name);
    }
    finish(f, info, names);
    group.set_attr("run_identity", identity_);
    f.close();
  }
  out.commit();
  std::error_code ec;
  fs::remove_all(parts_, ec);
}


std::string EpisodeStore::encode_part(EpisodeKind kind, int64_t index, const EpisodeRecord& record,
                                      const std::function<void(h5::Group&)>& annotate) {
  const char* dir = std::getenv("TMPDIR");
  std::string path = std::string(dir && *dir ? dir : "/tmp") + "/ipress-part-XXXXXX";
  const int fd = ::mkstemp(path.data());
  if (fd < 0) throw Error("encode_part: cannot make a temporary file in " + path.substr(0, path.rfind('/')));
  ::close(fd);
  std::string bytes;
  try {
    write_part_file(path, kind, index, record, annotate);
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    if (!in.good() && !in.eof()) throw Error("encode_part: cannot read back " + path);
  } catch (...) {
    std::error_code ec;
    fs::remove(path, ec);
    throw;
  }
  std::error_code ec;
  fs::remove(path, ec);
  return bytes;
}

void EpisodeStore::write_part_bytes(int64_t index, const std::string& bytes) const {
  if (index < 0 || index >= options_.episodes)
    throw Error(options_.what + ": episode " + std::to_string(index) + " outside 0.." + std::to_string(options_.episodes - 1));
  write_bytes_atomic(part_path(index), std::vector<uint8_t>(bytes.begin(), bytes.end()));
  if (!part_is_complete(part_path(index), episode_name(options_.kind, index)))
    throw Error(options_.what + ": " + part_path(index) + ": the part a rank sent is not a complete episode");
}

EpisodeRun share_episode_run(const EpisodeStore* store) {
  EpisodeRun run;
  int64_t head[2] = {0, 0};
  if (store) {
    run.complete = store->complete();
    run.todo = store->todo();
    run.resumed = store->resumed();
    head[0] = run.complete ? 1 : 0;
    head[1] = run.resumed;
  }
  dist::broadcast(head, sizeof head);
  dist::broadcast(run.todo);
  run.complete = head[0] != 0;
  run.resumed = head[1];
  return run;
}

void produce_episodes(const EpisodeStore* store, EpisodeKind kind, const EpisodeRun& run, int threads,
                      const std::function<ProducedEpisode(int64_t index, int worker)>& produce,
                      const std::function<void(int64_t index, bool success)>& written) {
  if (!dist::active()) {
    if (!store) throw Error("produce_episodes: no store");
    std::mutex mu;
    for_each_item(run.todo, threads, [&](int64_t i, int w) {
      ProducedEpisode e = produce(i, w);
      store->write(i, e.record, e.annotate);
      std::lock_guard<std::mutex> lock(mu);
      if (written) written(i, e.record.success);
    });
    return;
  }
  // Round-robin shares, run in rounds of `threads` episodes per rank; after each round rank 0
  // stores the others' episodes of that round (messages: index, success, part bytes).
  const int ranks = dist::size(), me = dist::rank();
  std::vector<std::vector<int64_t>> share(static_cast<size_t>(ranks));
  for (size_t k = 0; k < run.todo.size(); ++k) share[k % size_t(ranks)].push_back(run.todo[k]);
  const int64_t per_round = std::max(1, threads);
  const int64_t rounds = (int64_t(share[0].size()) + per_round - 1) / per_round;  // rank 0's share is the longest
  constexpr int kTag = 7101;
  std::mutex mu;
  for (int64_t r = 0; r < rounds; ++r) {
    auto round_of = [&](int rank) {
      const auto& s = share[size_t(rank)];
      const size_t a = std::min(s.size(), size_t(r * per_round)), b = std::min(s.size(), size_t((r + 1) * per_round));
      return std::vector<int64_t>(s.begin() + long(a), s.begin() + long(b));
    };
    const std::vector<int64_t> mine = round_of(me);
    std::vector<std::string> outgoing(mine.size());
    std::vector<int64_t> slots(mine.size());
    for (size_t k = 0; k < mine.size(); ++k) slots[k] = int64_t(k);
    for_each_item(slots, threads, [&](int64_t k, int w) {
      const int64_t i = mine[size_t(k)];
      ProducedEpisode e = produce(i, w);
      if (store) {
        store->write(i, e.record, e.annotate);
        std::lock_guard<std::mutex> lock(mu);
        if (written) written(i, e.record.success);
      } else {
        std::string msg(9, '\0');
        std::memcpy(msg.data(), &i, 8);
        msg[8] = e.record.success ? 1 : 0;
        outgoing[size_t(k)] = msg + EpisodeStore::encode_part(kind, i, e.record, e.annotate);
      }
    });
    if (store) {
      for (int src = 1; src < ranks; ++src)
        for (size_t k = 0, n = round_of(src).size(); k < n; ++k) {
          const std::string msg = dist::receive(src, kTag);
          if (msg.size() < 9) throw Error("produce_episodes: a short message from rank " + std::to_string(src));
          int64_t i = 0;
          std::memcpy(&i, msg.data(), 8);
          store->write_part_bytes(i, msg.substr(9));
          if (written) written(i, msg[8] != 0);
        }
    } else {
      for (const std::string& msg : outgoing) dist::send(msg, 0, kTag);
    }
    if (dist::agree_on_stop()) return;
  }
}

}  // namespace ipress::data
