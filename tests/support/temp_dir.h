#pragma once
// Test helper: a fresh scratch directory per test, removed with everything in it at scope exit.
// Named after the running test suite and test and the process id, so parallel ctest runs and
// repeated tests never share one.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

namespace ipress::testing {

struct TempDir {
  std::filesystem::path path;
  TempDir() {
    const ::testing::TestInfo* t = ::testing::UnitTest::GetInstance()->current_test_info();
    const std::string name = t ? std::string(t->test_suite_name()) + "_" + t->name() : "no_test";
    path = std::filesystem::temp_directory_path() / ("ipress_" + name + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string file(const std::string& name) const { return (path / name).string(); }
};

}  // namespace ipress::testing
