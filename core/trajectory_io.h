// TUM RGB-D trajectory files: one pose per line, "timestamp tx ty tz qx qy qz qw", the pose being
// world-from-camera (T_world_cam: point_in_world = T_world_cam * point_in_cam). As the TUM tools
// do, '#' starts a comment line, commas and tabs count as spaces and runs of spaces are one.
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace geogs {

struct StampedPose {
  double timestamp = 0.0;  ///< seconds
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
};
using Trajectory = std::vector<StampedPose>;

struct TrajectoryReadOptions {
  /// Require timestamps in increasing order. When false the poses are sorted by timestamp after reading.
  bool require_sorted = true;
  /// A timestamp that appears more than once keeps the pose of its LAST line, as the TUM benchmark's
  /// associate.py / evaluate_ate.py do (they read a file into a dictionary). Official files need it:
  /// freiburg2_xyz-groundtruth.txt repeats 8 timestamps. When false a repeated timestamp is an error.
  bool keep_last_of_duplicates = true;
  /// Quaternions whose norm differs from 1 by more than this are rejected (files store ~4-6
  /// decimals, so |q| is 1 to about 1e-4; 1e-2 catches swapped or garbage columns).
  double max_quaternion_norm_error = 1e-2;
  void Check() const;
};

/// Reads a TUM trajectory. Throws InputError with "file:line: <rule>: '<line text>'" for a
/// malformed line (wrong field count, non-numeric field, NaN/Inf, zero or far-from-unit
/// quaternion, unsorted timestamps, a repeated one unless keep_last_of_duplicates), and for a missing file or
/// one with no poses.
Trajectory readTumTrajectory(const std::string& path, const TrajectoryReadOptions& options = {});

/// kGeoGs: a "# timestamp tx ty tz qx qy qz qw" header, the quaternion with qw >= 0 (mapping-only runs, tools).
/// kOrbSlam3: no header and the quaternion's sign as the rotation gives it, as ORB-SLAM3's SaveTrajectoryTUM writes
/// (the tracker's CameraTrajectory_TUM.txt / KeyFrameTrajectory_TUM.txt). Both: 6 decimals for the timestamp, 9 for
/// the pose; both read back alike (the TUM tools skip '#' lines and treat q and -q as one rotation).
enum class TumWriteStyle { kGeoGs, kOrbSlam3 };

/// Writes a TUM trajectory atomically in `style`.
void writeTumTrajectory(const std::string& path, const Trajectory& trajectory,
                        TumWriteStyle style = TumWriteStyle::kGeoGs);

/// One TUM line for a pose (no newline); used by writers of TUM-style files.
std::string formatTumPose(double timestamp, const Eigen::Isometry3d& T_world_cam);

/// Parses one 4x4 row-major matrix from 16 numbers (Replica traj.txt line, 7-Scenes pose file)
/// and checks that the top-left 3x3 is a rotation (orthonormality error < rotation_tolerance, det > 0)
/// and the last row is 0 0 0 1. `where` names the file/line in errors.
Eigen::Isometry3d isometryFromRowMajor(const double m[16], const std::string& where,
                                       double rotation_tolerance = 1e-3);

}  // namespace geogs
