// The crash-safe, resumable episode file writer (data/episode_store.h).
#include "ipress/data/episode_store.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"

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

void EpisodeStore::write(int64_t index, const EpisodeRecord& record, const std::function<void(h5::Group&)>& annotate) const {
  if (index < 0 || index >= options_.episodes)
    throw Error(options_.what + ": episode " + std::to_string(index) + " outside 0.." + std::to_string(options_.episodes - 1));
  AtomicOutput part(part_path(index), options_.what);
  {
    h5::File f = h5::File::create(part.tmp().string());
    h5::Group g = write_episode(f, episode_name(options_.kind, index), record);
    if (annotate) annotate(g);
    f.close();
  }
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

}  // namespace ipress::data
