#include "core/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>

namespace geogs {
namespace {

std::mutex g_faults_mutex;
std::vector<std::string> g_test_faults;

bool listed(const std::string& list_item, const std::string& path) {
  if (list_item.empty()) return false;
  if (list_item == path) return true;
  return std::filesystem::path(path).filename().string() == list_item;
}

/// Whether an injected fault names this output.
bool faultInjected(const std::string& path) {
  if (const char* env = std::getenv("GEOGS_FAIL_OUTPUTS")) {
    std::string s(env);
    size_t start = 0;
    while (start <= s.size()) {
      const size_t comma = s.find(',', start);
      const std::string item = s.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
      if (listed(item, path)) return true;
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
  }
  std::lock_guard<std::mutex> lock(g_faults_mutex);
  for (const std::string& item : g_test_faults)
    if (listed(item, path)) return true;
  return false;
}

std::string errnoText(int e) { return std::strerror(e); }

/// fsync of a file or directory by name; false with errno on failure.
bool syncPath(const std::string& p, bool directory) {
  const int fd = ::open(p.c_str(), directory ? (O_RDONLY | O_DIRECTORY) : O_RDONLY);
  if (fd < 0) return false;
  const int rc = ::fsync(fd);
  const int saved = errno;
  ::close(fd);
  errno = saved;
  return rc == 0;
}

}  // namespace

AtomicOutputFile::AtomicOutputFile(std::string path) : path_(std::move(path)) {
  // Same directory as the target, so the rename cannot cross file systems; the pid keeps two processes
  // (which the output-directory lock should prevent anyway) from sharing one temporary.
  const std::filesystem::path p(path_);
  temp_ = (p.parent_path() / ("." + p.filename().string() + ".tmp-" + std::to_string(::getpid()))).string();
}

AtomicOutputFile::~AtomicOutputFile() {
  if (!committed_) ::unlink(temp_.c_str());
}

void AtomicOutputFile::commit() {
  if (committed_) return;
  if (!syncPath(temp_, false)) {
    const int e = errno;
    ::unlink(temp_.c_str());
    throw OutputError(path_, path_ + ": cannot write: fsync failed: " + errnoText(e));
  }
  if (faultInjected(path_)) {
    ::unlink(temp_.c_str());
    throw OutputError(path_, path_ + ": cannot write: " + errnoText(ENOSPC) + " (injected fault)");
  }
  if (std::rename(temp_.c_str(), path_.c_str()) != 0) {
    const int e = errno;
    ::unlink(temp_.c_str());
    throw OutputError(path_, path_ + ": cannot write: rename from " + temp_ + " failed: " + errnoText(e));
  }
  committed_ = true;
  // Make the rename itself durable; a directory that cannot be opened for this is not an error.
  std::string dir = std::filesystem::path(path_).parent_path().string();
  syncPath(dir.empty() ? std::string(".") : dir, true);
}

void writeFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& fill) {
  AtomicOutputFile file(path);
  {
    std::ofstream out(file.tempPath(), std::ios::binary | std::ios::trunc);
    if (!out)
      throw OutputError(path, path + ": cannot open for writing (" + errnoText(errno) +
                                  "; directory missing or not writable?)");
    fill(out);
    out.flush();
    if (!out) throw OutputError(path, path + ": I/O error while writing (disk full?)");
    out.close();
    if (out.fail()) throw OutputError(path, path + ": I/O error while closing (disk full?)");
  }
  file.commit();
}

void setOutputFaultsForTesting(std::vector<std::string> names) {
  std::lock_guard<std::mutex> lock(g_faults_mutex);
  g_test_faults = std::move(names);
}

void OutputFailures::attempt(const std::string& path, const std::function<void()>& write) {
  try {
    write();
  } catch (const OutputError& e) {
    failures_.push_back({e.path(), e.what()});
  } catch (const InputError& e) {
    failures_.push_back({path, e.what()});
  }
}

bool OutputFailures::contains(const std::string& path) const {
  for (const OutputFailure& f : failures_)
    if (f.path == path) return true;
  return false;
}

void OutputFailures::append(const OutputFailures& other) {
  failures_.insert(failures_.end(), other.failures_.begin(), other.failures_.end());
}

std::string OutputFailures::describe() const {
  if (failures_.empty()) return "";
  std::string s = std::to_string(failures_.size()) + (failures_.size() == 1 ? " output" : " outputs") + " failed: ";
  for (size_t i = 0; i < failures_.size(); ++i) s += (i ? "; " : "") + failures_[i].message;
  return s;
}

void OutputFailures::throwIfAny() const {
  if (!failures_.empty()) throw OutputError(failures_.front().path, describe());
}

}  // namespace geogs
