#include "fuzz_support.h"

#include <sys/stat.h>

#include <filesystem>
#include <fstream>

#include "ipress/data/dataset.h"
#include "ipress/data/feature_cache.h"
#include "ipress/eval/report.h"

namespace ipress::fuzz {

std::string scratch_dir() {
  // Never destroyed (the exit handler below runs after static destructors may have).
  static const std::string* const dir = [] {
    struct stat st {};
    std::string base = "/dev/shm";
    if (stat(base.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
      const char* t = std::getenv("TMPDIR");
      base = t && *t ? t : "/tmp";
    }
    auto* d = new std::string(base + "/ipress-fuzz-" + std::to_string(getpid()));
    mkdir(d->c_str(), 0700);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(scratch_dir(), ec);
    });
    return d;
  }();
  return *dir;
}

std::string write_input(const std::string& name, const uint8_t* data, size_t size) {
  const std::string path = scratch_dir() + "/" + name;
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  f.close();
  if (!f) {
    std::fprintf(stderr, "fuzz: cannot write %s\n", path.c_str());
    std::abort();
  }
  return path;
}

void read_episode_file(const std::string& path) {
  run_expecting_clean_errors(path, [&] {
    data::DatasetReader r(path);
    for (const std::string& name : r.episodes()) (void)r.meta(name);
  });
  if (!run_expecting_clean_errors(path, [&] { data::validate_dataset(path); })) return;
  run_expecting_clean_errors(path, [&] {
    data::DatasetReader r(path);
    for (const std::string& name : r.episodes()) {
      (void)r.load(name);
      (void)r.frames(name, 0, 1);
    }
    (void)r.mask("train");
    (void)r.mask("valid");
    (void)eval::read_policy_result(path, r.info().kind == data::EpisodeKind::Demos);
  });
}

void read_feature_cache(const std::string& path) {
  run_expecting_clean_errors(path, [&] {
    data::FeatureCache c(path);
    for (const std::string& ep : c.episodes()) {
      const int64_t T = c.num_steps(ep);
      const std::vector<float> e = c.embedding(ep), l = c.logits(ep);
      const std::vector<uint8_t> s = c.predicted_state(ep);
      if (static_cast<int64_t>(e.size()) != T * c.embedding_dim() ||
          static_cast<int64_t>(l.size()) != T * c.num_classes() || static_cast<int64_t>(s.size()) != T) {
        std::fprintf(stderr, "fuzz: %s: episode %s has T %lld, D %lld, C %lld but %zu embedding, %zu logit, %zu state values\n",
                     path.c_str(), ep.c_str(), static_cast<long long>(T), static_cast<long long>(c.embedding_dim()),
                     static_cast<long long>(c.num_classes()), e.size(), l.size(), s.size());
        std::abort();  // the reader promised (T, D), (T, C), (T,)
      }
    }
  });
}

}  // namespace ipress::fuzz
