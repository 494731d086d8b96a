#pragma once
// The one exception type libipress throws for bad input and misuse. The message names the
// file, op or shapes involved, so a tool can print it as-is and exit non-zero.
#include <stdexcept>
#include <string>

namespace ipress {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace ipress
