// An HDF5 episode file (demonstrations or an evaluation's rollouts) as `inspect`, `train-policy`,
// `features` and `wasserstein-report` read it: open, full schema validation, then every reader on a
// file that validated. The raw bytes go through Debian's libhdf5 1.10.8 first (its own parser is
// part of what is fuzzed here); fuzz_dataset_schema mutates valid files structurally instead.
#include "fuzz_support.h"
#include "ipress/data/dataset.h"
#include "ipress/eval/report.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace ipress;
  const std::string path = fuzz::write_input("episodes.h5", data, size);
  fuzz::run_expecting_clean_errors(path, [&] {
    data::DatasetReader r(path);
    for (const std::string& name : r.episodes()) (void)r.meta(name);
  });
  if (!fuzz::run_expecting_clean_errors(path, [&] { data::validate_dataset(path); })) return 0;
  fuzz::run_expecting_clean_errors(path, [&] {
    data::DatasetReader r(path);
    for (const std::string& name : r.episodes()) {
      const data::EpisodeRecord e = r.load(name);
      (void)r.frames(name, 0, 1);
      (void)e;
    }
    (void)r.mask("train");
    (void)r.mask("valid");
    (void)eval::read_policy_result(path, r.info().kind == data::EpisodeKind::Demos);
  });
  return 0;
}
