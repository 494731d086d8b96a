#pragma once
// Library version, as built (for --version, checkpoint and dataset metadata).
#include <string>

namespace ipress {

/// "MAJOR.MINOR.PATCH" of the libipress that is linked (not the headers compiled against).
std::string version_string();
/// The source commit it was built from (`git describe --always --dirty`, e.g. "5ea677f1a2b3" or
/// "5ea677f1a2b3-dirty"), "unknown" when built outside a git checkout.
std::string build_commit();

}  // namespace ipress
