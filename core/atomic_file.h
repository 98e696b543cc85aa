// Atomic outputs: every file a run writes goes to a temporary name in the same directory, is flushed,
// fsync'd and checked, and only then renamed over its final name. A reader, a crash, a full disk or a
// signal therefore sees either the previous file or the whole new one, never a prefix; and a failed write
// leaves no temporary behind.
//
// Fault injection (tests, scripts/reliability checks): the environment variable GEOGS_FAIL_OUTPUTS, a
// comma-separated list of file names (or full paths), makes the commit of each matching output fail as a
// full disk would (ENOSPC) after its content was written. setOutputFaultsForTesting() does the same from
// inside a test process.
#pragma once

#include <functional>
#include <ostream>
#include <string>
#include <vector>

#include "core/error.h"

namespace geogs {

/// An output could not be written. An InputError, so that the programs' "bad input or environment: exit 2"
/// handling applies; what() names the file.
class OutputError : public InputError {
 public:
  OutputError(std::string path, const std::string& what) : InputError(what), path_(std::move(path)) {}
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

/// For writers that need a file name (libpng, stb): write to tempPath(), then commit().
class AtomicOutputFile {
 public:
  explicit AtomicOutputFile(std::string path);
  ~AtomicOutputFile();  ///< removes the temporary unless committed
  AtomicOutputFile(const AtomicOutputFile&) = delete;
  AtomicOutputFile& operator=(const AtomicOutputFile&) = delete;

  const std::string& path() const { return path_; }
  const std::string& tempPath() const { return temp_; }
  /// fsyncs the temporary, renames it to path() and fsyncs the directory. Throws OutputError.
  void commit();

 private:
  std::string path_, temp_;
  bool committed_ = false;
};

/// Writes `path` atomically with the text or bytes `fill` streams. Throws OutputError naming the file on
/// any failure (cannot create, write error, fsync, rename, injected fault); the old file is then untouched.
void writeFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& fill);

/// Test seam: outputs whose file name or path is in `names` fail at commit (in addition to
/// GEOGS_FAIL_OUTPUTS). An empty list clears it.
void setOutputFaultsForTesting(std::vector<std::string> names);

/// Outputs that failed while saving a run: each is attempted, a failure is recorded and the next goes on.
struct OutputFailure {
  std::string path;
  std::string message;
};

class OutputFailures {
 public:
  /// Runs `write`; an InputError (OutputError included) is recorded against `path` instead of propagating.
  void attempt(const std::string& path, const std::function<void()>& write);
  void add(OutputFailure f) { failures_.push_back(std::move(f)); }
  void append(const OutputFailures& other);
  bool empty() const { return failures_.empty(); }
  /// Whether the output at `path` failed.
  bool contains(const std::string& path) const;
  const std::vector<OutputFailure>& list() const { return failures_; }
  /// "N output(s) failed: <message>; <message>" (empty when none failed).
  std::string describe() const;
  /// Throws OutputError (the first failed path) with describe() when any failed.
  void throwIfAny() const;

 private:
  std::vector<OutputFailure> failures_;
};

}  // namespace geogs
