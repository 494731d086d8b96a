#pragma once
// The crash-safe, resumable writer of an episode file: `collect`'s demonstrations and `evaluate`'s
// rollouts both go through it (layout: data/dataset.h, datasets/SCHEMA.md).
//
// Episode i is written, as soon as it is finished, to <out>.parts/<name>.h5 (under a temporary
// name, then renamed), so the parts directory only ever holds complete episodes. assemble() merges
// the parts in index order into <out>.tmp, lets the caller add the masks and /data attributes,
// renames <out>.tmp onto <out> and removes the parts. A process killed at any moment therefore
// leaves either no file at <out> or a complete one. <out>.parts/run.json holds the run's identity
// (every setting that decides the episodes' content); a later run with resume reuses the parts
// of an identical run and refuses those of another. The finished file keeps the identity as the
// /data attribute run_identity, so that resuming a run that had finished finds it complete (a
// kill between the rename and the caller's own bookkeeping loses nothing).
//
// One writer per output: the store holds the OutputLock of <out> for its lifetime.
// Errors (ipress::Error naming the path, nothing written at <out>): missing or read-only output
// directory, <out> exists without overwrite, parts exist without resume or overwrite, parts of a
// run with another identity, a part or the final file that cannot be written.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "ipress/base/output_lock.h"
#include "ipress/data/dataset.h"
#include "ipress/data/episode.h"
#include "ipress/data/hdf5.h"

namespace ipress::data {

struct EpisodeStoreOptions {
  std::string out;             // the final file
  EpisodeKind kind = EpisodeKind::Demos;
  int64_t episodes = 0;        // indices 0 .. episodes-1
  std::string identity_json;   // JSON of everything that decides the episodes (compared on resume)
  bool resume = false;         // reuse the parts of an interrupted run with the same identity
  bool overwrite = false;      // replace <out>; without resume also discard any parts
  std::string what = "write";  // the stage, in messages ("collect", "evaluate")
};

class EpisodeStore {
 public:
  explicit EpisodeStore(const EpisodeStoreOptions& options);
  EpisodeStore(const EpisodeStore&) = delete;
  EpisodeStore& operator=(const EpisodeStore&) = delete;

  /// Where the parts of out live (<out>.parts), e.g. to tell whether an attempt can be resumed.
  static std::string parts_dir(const std::string& out);

  /// The indices still to be produced, ascending; and how many complete parts were reused.
  const std::vector<int64_t>& todo() const { return todo_; }
  int64_t resumed() const { return resumed_; }
  /// True when resume found <out> finished by a run with the same identity: nothing to do
  /// (visit_existing reads it; write and assemble must not be called).
  bool complete() const { return complete_; }
  /// visit(i, group) for every episode of the finished <out>, in index order.
  void visit_existing(const std::function<void(int64_t, const h5::Group&)>& visit) const;

  /// Writes episode i to its part; annotate (may be empty) adds attributes to its group. Safe to
  /// call from several threads at once (for different i).
  void write(int64_t index, const EpisodeRecord& record, const std::function<void(h5::Group&)>& annotate = {}) const;

  /// Merges every episode into <out>: visit(i, group) sees each merged episode in index order
  /// (for summaries: every episode, reused or new); finish(file, info, names) then adds the masks
  /// and /data attributes, with info = base plus the rates of episode 0. Removes the parts.
  void assemble(DatasetInfo base, const std::function<void(int64_t, const h5::Group&)>& visit,
                const std::function<void(h5::File&, const DatasetInfo&, const std::vector<std::string>&)>& finish);

 private:
  std::string part_path(int64_t index) const;
  EpisodeStoreOptions options_;
  std::unique_ptr<OutputLock> lock_;
  std::string parts_;
  std::string identity_;  // canonical JSON text
  std::vector<int64_t> todo_;
  int64_t resumed_ = 0;
  bool complete_ = false;
};

}  // namespace ipress::data
