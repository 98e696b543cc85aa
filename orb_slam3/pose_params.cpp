#include "orb_slam3/pose_params.h"

#include <ceres/rotation.h>

namespace geogs::orb {

void poseToParams(const Eigen::Isometry3d& T, double* p) {
  Eigen::AngleAxisd aa(T.rotation());
  const Eigen::Vector3d v = aa.axis() * aa.angle();
  p[0] = v.x();
  p[1] = v.y();
  p[2] = v.z();
  p[3] = T.translation().x();
  p[4] = T.translation().y();
  p[5] = T.translation().z();
}

Eigen::Isometry3d paramsToPose(const double* p) {
  Eigen::Matrix3d R;
  ceres::AngleAxisToRotationMatrix(p, ceres::ColumnMajorAdapter3x3(R.data()));
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = Eigen::Vector3d(p[3], p[4], p[5]);
  return T;
}

}  // namespace geogs::orb
