#pragma once
// Library version, as built (for --version, checkpoint and dataset metadata).
#include <string>

namespace ipress {

/// "MAJOR.MINOR.PATCH" of the libipress that is linked (not the headers compiled against).
std::string version_string();

}  // namespace ipress
