#pragma once
// Support for the libFuzzer targets (tests/fuzz/README.md).
// The rule every target enforces: bad input may end only in an ipress::Error whose message names
// the input (the file path, or the source name of bytes in memory). Any other exception escapes
// (std::terminate -> abort: libFuzzer reports it), as does a message that does not name the input;
// ASan/UBSan report memory errors and undefined behaviour, and libFuzzer's -rss_limit_mb an
// allocation sized by the input instead of checked against it.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "ipress/base/error.h"

namespace ipress::fuzz {

/// A scratch directory of this process on a tmpfs when there is one (the readers take paths):
/// /dev/shm/ipress-fuzz-<pid>, else $TMPDIR or /tmp. Created on first use.
std::string scratch_dir();

/// Writes the bytes to <scratch_dir()>/<name> (replacing it) and returns the path.
std::string write_input(const std::string& name, const uint8_t* data, size_t size);

/// Runs f(); an ipress::Error is the expected outcome of bad input, but its message must name
/// `source`. Returns true if f() returned normally. IPRESS_FUZZ_VERBOSE=1 prints every message
/// caught (for triage: ./fuzz_x crash-file).
template <class F>
bool run_expecting_clean_errors(const std::string& source, F&& f) {
  try {
    f();
    return true;
  } catch (const ipress::Error& e) {
    if (std::getenv("IPRESS_FUZZ_VERBOSE")) std::fprintf(stderr, "fuzz: caught: %s\n", e.what());
    if (std::string(e.what()).find(source) == std::string::npos) {
      std::fprintf(stderr, "fuzz: an ipress::Error that does not name its input '%s': %s\n", source.c_str(), e.what());
      std::abort();
    }
    return false;
  }
}

/// What ipress reads of an episode file (demos or rollouts), as `inspect`, `train-policy`,
/// `features` and `wasserstein-report` do: open, full validation, then every reader on a file
/// that validated. Shared by fuzz_dataset and fuzz_dataset_schema.
void read_episode_file(const std::string& path);
/// What train-policy reads of a feature cache; aborts if a reader returns arrays that are not the
/// (T, D), (T, C), (T,) it promises. Shared by fuzz_feature_cache and fuzz_dataset_schema.
void read_feature_cache(const std::string& path);

}  // namespace ipress::fuzz
