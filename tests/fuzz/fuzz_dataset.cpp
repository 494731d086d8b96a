// An HDF5 episode file (demonstrations or an evaluation's rollouts) as `inspect`, `train-policy`,
// `features` and `wasserstein-report` read it (fuzz_support.h read_episode_file). The raw bytes go
// through Debian's libhdf5 1.10.8 first (its own parser is part of what is fuzzed here);
// fuzz_dataset_schema mutates valid files structurally instead.
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  ipress::fuzz::read_episode_file(ipress::fuzz::write_input("episodes.h5", data, size));
  return 0;
}
