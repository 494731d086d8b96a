// A pipeline stage record (<out>/.pipeline/<stage>.json), which decides whether a stage is skipped,
// resumed or rerun: whatever the file holds, reading it never throws.
#include <string>

#include "ipress/pipeline/pipeline.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const ipress::pipeline::StageRecord r =
      ipress::pipeline::parse_stage_record(std::string(reinterpret_cast<const char*>(data), size));
  (void)r;
  return 0;
}
