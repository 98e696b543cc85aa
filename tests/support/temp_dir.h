// Scratch folders of the tests: one per test process and name under the system's temp folder, so that tests
// running in parallel (ctest -j, one process each) never share one; the process removes them when it exits.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <system_error>

namespace geogs::test {

/// The folders tempDir made in this process, removed at its exit (a test's scratch files do not outlive it).
struct TempDirCleanup {
  std::set<std::filesystem::path> dirs;
  ~TempDirCleanup() {
    std::error_code ec;
    for (const auto& d : dirs) std::filesystem::remove_all(d, ec);
  }
};
inline TempDirCleanup& tempDirCleanup() {
  static TempDirCleanup cleanup;
  return cleanup;
}

/// <temp>/geogs_<name>_<pid>, created if missing (what an earlier call of the process put there stays).
inline std::filesystem::path tempDir(const std::string& name) {
  const std::filesystem::path d =
      std::filesystem::temp_directory_path() / ("geogs_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  tempDirCleanup().dirs.insert(d);
  return d;
}

/// tempDir(name), emptied first.
inline std::filesystem::path freshTempDir(const std::string& name) {
  std::filesystem::remove_all(std::filesystem::temp_directory_path() /
                              ("geogs_" + name + "_" + std::to_string(::getpid())));
  return tempDir(name);
}

/// Writes `text` to tempDir(dir)/file and returns the file's path.
inline std::string writeTempFile(const std::string& dir, const std::string& file, const std::string& text) {
  const std::string path = (tempDir(dir) / file).string();
  std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
  return path;
}

}  // namespace geogs::test
