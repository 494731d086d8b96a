// A feature cache (`ipress features`: per-step AST embeddings, logits and predicted states), as
// train-policy reads it (fuzz_support.h read_feature_cache).
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  ipress::fuzz::read_feature_cache(ipress::fuzz::write_input("features.h5", data, size));
  return 0;
}
