// Fuzz target: the TUM trajectory reader and the 4x4 pose-matrix reader (core/trajectory_io.cpp,
// core/text_parse.cpp), as the loaders and evaluate_trajectory call them. The first byte picks the reader
// options (sorted or not, duplicates kept or refused), the rest is the file.
// Accepted trajectories must be non-empty, strictly increasing in time, finite and rigid.
#include <cmath>
#include <string>

#include "core/error.h"
#include "core/text_parse.h"
#include "core/trajectory_io.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

bool isRigid(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.linear();
  return T.matrix().allFinite() && (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6 &&
         R.determinant() > 0;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace geogs;
  if (size == 0) return 0;
  static const std::string path = fuzz::scratchPath("trajectory.txt");
  fuzz::writeBytes(path, data + 1, size - 1);
  TrajectoryReadOptions options;
  options.require_sorted = (data[0] & 1) != 0;
  options.keep_last_of_duplicates = (data[0] & 2) != 0;
  try {
    const Trajectory t = readTumTrajectory(path, options);
    if (t.empty()) fuzz::fuzzFail("readTumTrajectory returned no poses without an error");
    for (size_t i = 0; i < t.size(); ++i) {
      if (!std::isfinite(t[i].timestamp) || !isRigid(t[i].T_world_cam))
        fuzz::fuzzFail("readTumTrajectory returned a non-finite or non-rigid pose at index " + std::to_string(i));
      if (i > 0 && !(t[i].timestamp > t[i - 1].timestamp))
        fuzz::fuzzFail("readTumTrajectory returned timestamps that do not increase at index " + std::to_string(i));
    }
  } catch (const InputError&) {
  }
  try {  // a 7-Scenes frame-NNNNNN.pose.txt
    const std::vector<double> m = readNumbers(path, 16);
    if (!isRigid(isometryFromRowMajor(m.data(), path))) fuzz::fuzzFail("isometryFromRowMajor returned a non-rigid pose");
  } catch (const InputError&) {
  }
  return 0;
}
