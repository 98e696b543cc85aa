// Helpers shared by the dataset tests: temp folders and "expect an InputError mentioning X".
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>
#include <vector>

#include <unistd.h>

#include "core/error.h"
#include "tests/support/temp_dir.h"

namespace geogs_test {

// A new empty folder under the system temp dir; the process id keeps concurrent test runs (ctest -j,
// several build trees) apart, and the process removes it at exit (tests/support/temp_dir.h).
inline std::string freshDir(const std::string& name) {
  const std::filesystem::path p =
      std::filesystem::temp_directory_path() / ("geogs_datasets_" + std::to_string(::getpid()) + "_" + name);
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  geogs::test::tempDirCleanup().dirs.insert(p);
  return p.string();
}

inline void writeText(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

template <typename F>
std::string inputErrorOf(F&& f) {
  try {
    f();
  } catch (const geogs::InputError& e) {
    return e.what();
  }
  return "<no InputError>";
}

}  // namespace geogs_test

#define EXPECT_INPUT_ERROR_MENTIONS(stmt, text)                              \
  do {                                                                       \
    const std::string msg_ = ::geogs_test::inputErrorOf([&] { stmt; });     \
    EXPECT_NE(msg_.find(text), std::string::npos) << "message: " << msg_;   \
  } while (0)
