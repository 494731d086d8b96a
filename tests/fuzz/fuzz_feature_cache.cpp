// A feature cache (`ipress features`: per-step AST embeddings, logits and predicted states), as
// train-policy reads it.
#include "fuzz_support.h"
#include "ipress/data/feature_cache.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace ipress;
  const std::string path = fuzz::write_input("features.h5", data, size);
  fuzz::run_expecting_clean_errors(path, [&] {
    data::FeatureCache c(path);
    for (const std::string& ep : c.episodes()) {
      const int64_t T = c.num_steps(ep);
      const std::vector<float> e = c.embedding(ep), l = c.logits(ep);
      const std::vector<uint8_t> s = c.predicted_state(ep);
      if (static_cast<int64_t>(e.size()) != T * c.embedding_dim() ||
          static_cast<int64_t>(l.size()) != T * c.num_classes() || static_cast<int64_t>(s.size()) != T)
        std::abort();  // the reader promised (T, D), (T, C), (T,)
    }
  });
  return 0;
}
