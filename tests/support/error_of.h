#pragma once
// Test helper: the message of the ipress::Error that fn throws, or "" when it throws none (any
// other exception propagates, so the test fails on it).
#include <functional>
#include <string>

#include "ipress/base/error.h"

namespace ipress::testing {

inline std::string error_of(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const ipress::Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace ipress::testing
