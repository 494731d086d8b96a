#pragma once
// One output, one writer: an exclusive advisory lock (flock) on "<path>.lock", held for the
// object's lifetime. A second process asking for the same output is refused with a message that
// names the holder's pid and command (written into the lock file). The kernel drops a flock when
// its holder dies, so a lock left by a killed process never blocks the next run (its lock file
// stays behind and is reused; a finished holder removes it). Locks are per output path: the
// pipeline locks its run directory, and its child processes lock their own output files beneath it.
// Errors (ipress::Error): the lock is held elsewhere, or the lock file cannot be created (the
// message names it and the reason, e.g. a read-only directory).
#include <string>

namespace ipress {

class OutputLock {
 public:
  /// `what` names the command for the messages ("pipeline", "train-policy"). wait = true blocks
  /// until the holder releases the lock instead of refusing (for outputs several processes may
  /// each need to bring up to date, such as a shared feature cache: the first rebuilds it, the
  /// others then find it valid).
  OutputLock(const std::string& path, const std::string& what, bool wait = false);
  ~OutputLock();
  OutputLock(const OutputLock&) = delete;
  OutputLock& operator=(const OutputLock&) = delete;
  const std::string& lock_path() const { return lock_path_; }

 private:
  std::string lock_path_;
  int fd_ = -1;
};

}  // namespace ipress
