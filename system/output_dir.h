// The output directory of one run. A run must not mix its files with another run's: a directory that
// holds an earlier run's outputs is refused unless the user asks to overwrite them (and then only the files
// this program writes are removed, never anything else the user keeps there), and a directory that another
// running process is writing into is refused outright (an flock on <dir>/.geogs-run.lock, released when the
// process ends, however it ends).
#pragma once

#include <string>
#include <vector>

namespace geogs::system {

/// File and folder names a run (and evaluate_rendering, which writes eval/) puts into its output directory.
const std::vector<std::string>& runOutputNames();

class OutputDirectory {
 public:
  /// Creates `dir` if needed and takes its lock. Throws InputError naming the directory when another
  /// process holds the lock, or when it holds outputs of an earlier run and `overwrite` is false;
  /// with `overwrite`, removes those outputs (only names from runOutputNames(); renders/ and eval/ only
  /// of the files this program writes there).
  OutputDirectory(std::string dir, bool overwrite);
  ~OutputDirectory();
  OutputDirectory(const OutputDirectory&) = delete;
  OutputDirectory& operator=(const OutputDirectory&) = delete;
  const std::string& path() const { return dir_; }

 private:
  std::string dir_;
  int lock_fd_ = -1;
};

}  // namespace geogs::system
