#include "system/output_dir.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "core/error.h"

namespace geogs::system {
namespace fs = std::filesystem;

namespace {

constexpr const char* kLockName = ".geogs-run.lock";

/// Inside renders/ and eval/: what this program writes there (everything else is the user's).
bool isOurFileIn(const std::string& folder, const std::string& name) {
  auto ends = [&](const char* suffix) {
    const size_t n = std::strlen(suffix);
    return name.size() >= n && name.compare(name.size() - n, n, suffix) == 0;
  };
  if (folder == "renders") return name.rfind("kf_", 0) == 0 && ends(".png");
  if (folder == "eval")
    return name == "per_frame.csv" || name == "summary.json" || name == "psnr_along_trajectory.png" ||
           name == "trajectory_topdown.png" || (name.rfind("strip_", 0) == 0 && ends(".png"));
  return false;
}

}  // namespace

// keyframes.log is not listed: a replay may read its record from the folder it writes into, and --overwrite must not
// delete that input (a recording run replaces it atomically).
const std::vector<std::string>& runOutputNames() {
  static const std::vector<std::string> names = {
      "CameraTrajectory_TUM.txt", "KeyFrameTrajectory_TUM.txt", "MapperTrajectory_TUM.txt", "TrackingTime.txt",
      "map.ply", "cameras.json", "training_log.csv", "mapper_stats.json", "summary.json", "camera.yaml", "mapper.yaml",
      "resources.csv", "renders", "eval"};
  return names;
}

OutputDirectory::OutputDirectory(std::string dir, bool overwrite) : dir_(std::move(dir)) {
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec) throwInputError(dir_, "cannot create output directory: " + ec.message());
  const std::string lock_path = (fs::path(dir_) / kLockName).string();
  lock_fd_ = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd_ < 0) throwInputError(dir_, std::string("cannot create the run lock: ") + std::strerror(errno));
  if (::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
    ::close(lock_fd_);
    lock_fd_ = -1;
    throwInputError(dir_, "another run is writing into this output directory (its lock " + lock_path +
                              " is held); wait for it or choose another directory");
  }
  std::vector<std::string> found;
  for (const std::string& name : runOutputNames())
    if (fs::exists(fs::path(dir_) / name, ec)) found.push_back(name);
  if (found.empty()) return;
  if (!overwrite) {
    std::string list;
    for (const std::string& n : found) list += (list.empty() ? "" : ", ") + n;
    ::close(lock_fd_);
    lock_fd_ = -1;
    throwInputError(dir_, "output directory", "holds an earlier run's outputs (" + list + ")",
                    "must be new or empty of them: pass --overwrite to replace them, or choose another directory");
  }
  for (const std::string& name : found) {
    const fs::path p = fs::path(dir_) / name;
    if (fs::is_directory(p, ec)) {
      std::vector<fs::path> ours;
      for (const auto& e : fs::directory_iterator(p, ec))
        if (e.is_regular_file() && isOurFileIn(name, e.path().filename().string())) ours.push_back(e.path());
      for (const fs::path& f : ours)
        if (!fs::remove(f, ec) && ec) throwInputError(f.string(), "cannot remove the earlier run's output: " + ec.message());
      std::error_code keep;
      fs::remove(p, keep);  // succeeds only when nothing of the user's is left inside; else it stays
    } else if (!fs::remove(p, ec) && ec) {
      throwInputError(p.string(), "cannot remove the earlier run's output: " + ec.message());
    }
  }
}

OutputDirectory::~OutputDirectory() {
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the flock
}

}  // namespace geogs::system
