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

namespace geogs_test {

// A new empty folder under the system temp dir; the process id keeps concurrent test runs (ctest -j,
// several build trees) apart.
struct TempDirRegistry {
  std::vector<std::filesystem::path> dirs;
  ~TempDirRegistry() {
    std::error_code ec;
    for (const auto& d : dirs) std::filesystem::remove_all(d, ec);
  }
};
inline TempDirRegistry& tempDirs() {
  static TempDirRegistry registry;  // removes every folder at process exit
  return registry;
}

inline std::string freshDir(const std::string& name) {
  const std::filesystem::path p =
      std::filesystem::temp_directory_path() / ("geogs_datasets_" + std::to_string(::getpid()) + "_" + name);
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  tempDirs().dirs.push_back(p);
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
