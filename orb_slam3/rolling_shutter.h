// Rolling-shutter compensation of keypoints (our extension; ORB-SLAM3 assumes a global shutter).
//
// A rolling-shutter sensor exposes its rows one after another: row r of an image with timestamp t is taken
// at t + tau(r), tau(r) = (r / (H - 1) - 1/2) * readout, so the frame's timestamp (and its estimated pose)
// belongs to the middle row. While the camera moves, each keypoint is seen from the pose of its own row, an
// image distortion that no single pose explains (the shear of a panning camera, the stretch of a tilting one).
// Under the constant-velocity model the tracker already uses, the camera's pose at its row is
//   T_world_cam(t + tau) = T_world_cam(t) * Exp(tau * xi),   xi = (omega, v): body-frame twist per second,
// and a keypoint with bearing b (and depth d) seen at t + tau is moved to where the middle row's camera sees
// the same point: P_mid = Exp(tau * omega) * (d * b) + tau * v, projected back (first order in tau for the
// translation; without depth only the rotation applies, as for a point at infinity). This is the
// "rotation + translation" rolling-shutter model of Hedborg et al. (CVPR 2012) / Kerl et al. (ICCV 2015),
// reduced to a per-frame correction with the motion model's velocity, which keeps every residual of pose
// optimisation and bundle adjustment unchanged.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <vector>

#include "core/camera.h"

namespace geogs::orb {

/// Body-frame twist of the camera per second: T_world_cam(t + s) = T_world_cam(t) * Exp(s * [omega, v]).
struct CameraTwist {
  Eigen::Vector3d omega = Eigen::Vector3d::Zero();     ///< angular velocity, rad/s (camera axes)
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();  ///< linear velocity, m/s (camera axes)
};

/// The twist of a constant-velocity step T_cur_last (pose change from the last frame to the current one,
/// as the tracker's motion model stores it) taken over dt seconds. Throws InputError unless dt > 0.
CameraTwist twistFromStep(const Eigen::Isometry3d& T_cur_last, double dt);

/// Capture time of an image row relative to the frame's timestamp: (row / (H - 1) - 1/2) * readout.
double rowTimeOffset(double row, int image_height, double readout_seconds);

/// Moves undistorted keypoints from their rows' capture times to the middle row's (see the file comment).
///   camera        undistorted pinhole (fx, fy, cx, cy, height); its distortion is not used here
///   rows          [N] sensor row of each keypoint AS DETECTED (distorted image), which sets its time
///   keys_un       [N] undistorted pixel positions, moved in place
///   depth         [N] metres, <= 0 = none; a keypoint with depth gets its depth at the middle row
///   twist         camera motion during the frame; readout_seconds: first to last row (0 = global shutter)
void compensateRollingShutter(const PinholeIntrinsics& camera, const std::vector<float>& rows, double readout_seconds,
                              const CameraTwist& twist, std::vector<cv::Point2f>* keys_un, std::vector<float>* depth);

/// The inverse model, for tests and the generator: where a camera whose middle row is at T_cam_world and
/// that moves with `twist` sees the world point X on its rolling-shutter image (the row found by fixed-point
/// iteration on the row's own pose). Returns false if X is behind the camera at its row.
bool projectRollingShutter(const PinholeIntrinsics& camera, const Eigen::Isometry3d& T_cam_world,
                           const CameraTwist& twist, double readout_seconds, const Eigen::Vector3d& X_world,
                           Eigen::Vector2d* pixel, double* depth);

}  // namespace geogs::orb
