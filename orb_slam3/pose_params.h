// Ceres' parameterisation of a pose here: six doubles [angle-axis, t] of T_cam_world. Shared by the feature
// optimisers (optimizer.h) and the dense depth term (dense_depth.h), which both solve for poses with Ceres.
#pragma once

#include <Eigen/Geometry>

namespace geogs::orb {

/// p6 = [angle-axis of R, t] of T.
void poseToParams(const Eigen::Isometry3d& T, double* p6);
/// The inverse of poseToParams.
Eigen::Isometry3d paramsToPose(const double* p6);

}  // namespace geogs::orb
