#include "core/trajectory_io.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/text_parse.h"

namespace geogs {

void TrajectoryReadOptions::Check() const {
  GEOGS_CHECK_OPTION("TrajectoryReadOptions", *this, max_quaternion_norm_error,
                     std::isfinite(max_quaternion_norm_error) && max_quaternion_norm_error > 0 &&
                         max_quaternion_norm_error < 1,
                     "finite and in (0, 1)");
}

Trajectory readTumTrajectory(const std::string& path, const TrajectoryReadOptions& options) {
  options.Check();
  Trajectory traj;
  forEachDataLine(path, "trajectory file", [&](const DataLine& l) {
    const std::vector<std::string>& fields = l.fields;
    const std::string& where = l.where;
    const std::string& line = l.text;
    if (fields.size() != 8)
      throwInputError(where, "expected 8 fields 'timestamp tx ty tz qx qy qz qw', got " +
                                 std::to_string(fields.size()) + ": '" + line + "'");
    double v[8];
    for (int i = 0; i < 8; ++i) v[i] = parseFiniteDouble(fields[static_cast<size_t>(i)], where, line);
    const Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);  // Eigen order (w, x, y, z)
    const double norm = q.norm();
    if (!(std::abs(norm - 1.0) <= options.max_quaternion_norm_error))
      throwInputError(where, "quaternion norm", norm,
                      "must be 1 within " + std::to_string(options.max_quaternion_norm_error) + ": '" + line + "'");
    StampedPose p;
    p.timestamp = v[0];
    p.T_world_cam.setIdentity();
    p.T_world_cam.linear() = q.normalized().toRotationMatrix();
    p.T_world_cam.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    if (options.require_sorted && !traj.empty() && p.timestamp < traj.back().timestamp)
      throwInputError(where, "timestamp", fields[0],
                      "must not be smaller than the previous line's (" + std::to_string(traj.back().timestamp) +
                          "): timestamps must increase: '" + line + "'");
    traj.push_back(p);
  });
  if (traj.empty()) throwInputError(path, "trajectory file contains no poses");
  // Stable, so that of a repeated timestamp the file's last line stays last.
  if (!options.require_sorted)
    std::stable_sort(traj.begin(), traj.end(),
                     [](const StampedPose& a, const StampedPose& b) { return a.timestamp < b.timestamp; });
  Trajectory unique;
  unique.reserve(traj.size());
  for (const StampedPose& p : traj) {
    if (unique.empty() || unique.back().timestamp != p.timestamp) {
      unique.push_back(p);
    } else if (options.keep_last_of_duplicates) {
      unique.back() = p;  // the last line of a repeated timestamp wins, as in the TUM tools
    } else {
      throwInputError(path, "timestamp", p.timestamp, "appears twice (keep_last_of_duplicates is off)");
    }
  }
  return unique;
}

namespace {
std::string formatTumLine(double timestamp, const Eigen::Isometry3d& T_world_cam, bool canonical_sign) {
  Eigen::Quaterniond q(T_world_cam.rotation());
  if (canonical_sign && q.w() < 0) q.coeffs() *= -1.0;
  const Eigen::Vector3d t = T_world_cam.translation();
  char buf[256];
  std::snprintf(buf, sizeof(buf), "%.6f %.9f %.9f %.9f %.9f %.9f %.9f %.9f", timestamp, t.x(), t.y(), t.z(), q.x(),
                q.y(), q.z(), q.w());
  return buf;
}
}  // namespace

std::string formatTumPose(double timestamp, const Eigen::Isometry3d& T_world_cam) {
  return formatTumLine(timestamp, T_world_cam, true);
}

void writeTumTrajectory(const std::string& path, const Trajectory& trajectory, TumWriteStyle style) {
  const bool geogs = style == TumWriteStyle::kGeoGs;
  writeFileAtomically(path, [&](std::ostream& out) {
    if (geogs) out << "# timestamp tx ty tz qx qy qz qw (T_world_cam)\n";
    for (const StampedPose& p : trajectory) out << formatTumLine(p.timestamp, p.T_world_cam, geogs) << '\n';
  });
}

Eigen::Isometry3d isometryFromRowMajor(const double m[16], const std::string& where, double rotation_tolerance) {
  for (int i = 0; i < 16; ++i)
    if (!std::isfinite(m[i])) throwInputError(where, "matrix[" + std::to_string(i) + "]", m[i], "must be finite");
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = m[r * 4 + c];
  const double row_err = (M.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff();
  if (row_err > 1e-6) throwInputError(where, "last row", M.row(3), "must be 0 0 0 1");
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  const double ortho_err = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (!(ortho_err <= rotation_tolerance) || R.determinant() <= 0)
    throwInputError(where, "rotation orthonormality error", ortho_err,
                    "must be <= " + std::to_string(rotation_tolerance) + " with det > 0 (not a rigid transform)");
  // Project onto SO(3) (nearest rotation in Frobenius norm) so that the isometry is exact.
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = svd.matrixU() * svd.matrixV().transpose();
  T.translation() = M.topRightCorner<3, 1>();
  return T;
}

}  // namespace geogs
