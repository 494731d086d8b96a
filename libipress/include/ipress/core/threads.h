#pragma once
// Thread count for libipress's parallel kernels (OpenMP inside the kernels' .cpp files only).
// Default: the IPRESS_NUM_THREADS environment variable if set to a positive integer, else all
// cores. set_num_threads(n) with n <= 0 restores "all cores". Thread-safe to read; set it
// between calls, not while kernels run on other threads.

namespace ipress {

void set_num_threads(int n);
int num_threads();

}  // namespace ipress
