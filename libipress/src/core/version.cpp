#include "ipress/core/version.h"

#include "ipress/version.h"

namespace ipress {

std::string version_string() { return IPRESS_VERSION_STRING; }

}  // namespace ipress
