#include "ipress/base/version.h"

#include "ipress/commit.h"
#include "ipress/version.h"

namespace ipress {

std::string version_string() { return IPRESS_VERSION_STRING; }

std::string build_commit() { return IPRESS_BUILD_COMMIT; }

}  // namespace ipress
