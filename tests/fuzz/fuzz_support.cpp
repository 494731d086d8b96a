#include "fuzz_support.h"

#include <sys/stat.h>

#include <filesystem>
#include <fstream>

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

}  // namespace ipress::fuzz
