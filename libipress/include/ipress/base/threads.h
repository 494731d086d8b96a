#pragma once
// Thread count for libipress's parallel kernels (OpenMP inside the kernels' .cpp files only).
// Default: the IPRESS_NUM_THREADS environment variable if set to a positive integer, else all
// cores. set_num_threads(n) with n <= 0 restores "all cores". Thread-safe to read; set it
// between calls, not while kernels run on other threads.

namespace ipress {

void set_num_threads(int n);
int num_threads();

/// The thread count for a library call's duration: n > 0 sets it, n <= 0 keeps the caller's; the
/// previous count is restored at the end of the scope (entry points such as train_policy use it,
/// so a program that calls them keeps its own setting).
class ThreadCountScope {
 public:
  explicit ThreadCountScope(int n) : previous_(num_threads()) {
    if (n > 0) set_num_threads(n);
  }
  ~ThreadCountScope() { set_num_threads(previous_); }
  ThreadCountScope(const ThreadCountScope&) = delete;
  ThreadCountScope& operator=(const ThreadCountScope&) = delete;

 private:
  int previous_;
};

}  // namespace ipress
