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
  /// The bytes write() would put in episode i's part (made in a temporary file under TMPDIR), for
  /// a rank of an MPI job that sends its episodes to rank 0; write_part_bytes stores them there.
  static std::string encode_part(EpisodeKind kind, int64_t index, const EpisodeRecord& record,
                                 const std::function<void(h5::Group&)>& annotate = {});
  void write_part_bytes(int64_t index, const std::string& bytes) const;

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

/// An episode run over the ranks of an MPI job (base/dist.h; one process: the plain loop). Rank 0
/// holds the store (its lock and parts; `store` is null on the others) and shares what is left to
/// do; the episodes still to do go round-robin to the ranks, each running its own on `threads`
/// workers; the other ranks send every finished episode to rank 0, which writes it as a part. So the
/// parts, and the assembled file, are those of one process, wherever the episodes ran.
struct EpisodeRun {
  bool complete = false;       // rank 0's store found <out> finished (nothing to do)
  std::vector<int64_t> todo;   // every rank's copy of rank 0's todo()
  int64_t resumed = 0;
};
EpisodeRun share_episode_run(const EpisodeStore* store);

/// One finished episode: its record and the attributes to add to its group.
struct ProducedEpisode {
  EpisodeRecord record;
  std::function<void(h5::Group&)> annotate;
};
/// Runs produce(i, worker) for this rank's share of run.todo and stores every episode through rank 0;
/// on rank 0, written(i, success) follows each stored episode (its own and the others'). A stop
/// request seen by any rank stops every rank after its current round of episodes.
void produce_episodes(const EpisodeStore* store, EpisodeKind kind, const EpisodeRun& run, int threads,
                      const std::function<ProducedEpisode(int64_t index, int worker)>& produce,
                      const std::function<void(int64_t index, bool success)>& written);

}  // namespace ipress::data
