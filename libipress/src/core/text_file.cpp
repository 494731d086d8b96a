#include "ipress/core/text_file.h"

#include <fstream>
#include <system_error>

#include "ipress/core/error.h"

namespace ipress {

void write_text_atomic(const std::filesystem::path& path, const std::string& text) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  std::error_code ec;
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (f) f << text;
    if (f) f.flush();
    if (!f) {
      f.close();
      std::filesystem::remove(tmp, ec);
      throw Error(path.string() + ": cannot write (" + tmp.string() + ")");
    }
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    const std::string why = ec.message();
    std::filesystem::remove(tmp, ec);
    throw Error(path.string() + ": cannot rename " + tmp.string() + " into place: " + why);
  }
}

}  // namespace ipress
