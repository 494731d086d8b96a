// safetensors bytes in memory: header length, JSON header, dtypes, shapes, offsets, metadata.
// A file that parses must survive a round trip: serialise, parse again, same tensors and metadata.
#include <cstdlib>

#include "fuzz_support.h"
#include "ipress/io/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace ipress;
  io::SafetensorsFile file;
  if (!fuzz::run_expecting_clean_errors("fuzz.safetensors",
                                        [&] { file = io::parse_safetensors(data, size, "fuzz.safetensors"); }))
    return 0;
  const std::vector<uint8_t> bytes = io::serialize_safetensors(file);
  const io::SafetensorsFile again = io::parse_safetensors(bytes.data(), bytes.size(), "round trip");
  if (again.names() != file.names() || again.metadata != file.metadata) std::abort();
  for (const std::string& n : file.names()) {
    const io::SafetensorsEntry &a = file.at(n), &b = again.at(n);
    if (a.dtype != b.dtype || a.shape != b.shape || a.bytes != b.bytes) std::abort();
    // Every accessor on a parsed tensor either works or throws ipress::Error.
    fuzz::run_expecting_clean_errors("fuzz.safetensors", [&] { (void)file.get_f32(n); });
    fuzz::run_expecting_clean_errors("fuzz.safetensors", [&] { (void)file.get_i64(n); });
  }
  return 0;
}
