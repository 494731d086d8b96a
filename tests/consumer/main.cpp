// A project outside the ipress tree, built against the installed package.
#include <ipress/base/version.h>
#include <ipress/version.h>

#include <cstdio>
#include <string>

int main() {
  const std::string v = ipress::version_string();
  if (v != IPRESS_VERSION_STRING) {
    std::fprintf(stderr, "version mismatch: library %s, headers %s\n", v.c_str(), IPRESS_VERSION_STRING);
    return 1;
  }
  std::printf("consumer linked ipress %s\n", v.c_str());
  return 0;
}
