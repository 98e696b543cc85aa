// The viewer's camera: orbit, fly and follow, as plain pose math (no GL), in the maps' convention: OpenCV
// cameras (x right, y down, z forward) and T_world_cam = camera-to-world, so point_in_world = T * point_in_cam.
//
// Mouse deltas are in screen pixels; a drag of d pixels turns the view by d / focal radians, so the point under
// the cursor stays under it for a pure rotation about the camera centre (small angles), whatever the window.
#pragma once

#include <Eigen/Geometry>

#include "core/camera.h"

namespace geogs::viewer {

/// Camera-to-world pose at `eye` looking at `target`, with `up` (world) appearing upwards in the image
/// (-y of the camera). Throws std::invalid_argument if eye == target or the view direction is parallel to up.
Eigen::Isometry3d lookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up);

/// Turntable camera around a target: yaw about `up`, pitch above the plane normal to it (clamped short of
/// the poles so that the up direction stays defined), distance from the target.
class OrbitCamera {
 public:
  OrbitCamera() = default;
  /// Starts at `T_world_cam`'s position and view direction, orbiting the point `distance` ahead of it.
  OrbitCamera(const Eigen::Isometry3d& T_world_cam, double distance, const Eigen::Vector3d& up);

  Eigen::Isometry3d pose() const;  ///< T_world_cam
  /// Left drag: yaw += dx / focal, pitch += dy / focal (drag down = look from higher up).
  void rotate(double dx_px, double dy_px, double focal_px);
  /// Right drag: moves the target (and camera) in the image plane so that a point at the target's depth
  /// follows the cursor: d_world = -(dx, dy) * distance / focal along the camera's x and y axes.
  void pan(double dx_px, double dy_px, double focal_px);
  /// Scroll: distance *= 0.9^steps (positive = closer), kept in [1e-3, 1e4] m.
  void zoom(double steps);

  Eigen::Vector3d target = Eigen::Vector3d::Zero();
  Eigen::Vector3d up = Eigen::Vector3d(0, -1, 0);  ///< world up (a camera's -y)
  double yaw = 0;       ///< radians, about up
  double pitch = 0;     ///< radians, above the horizontal plane, |pitch| <= kMaxPitch
  double distance = 3;  ///< metres from the target
  static constexpr double kMaxPitch = 1.55;  ///< ~89 degrees

 private:
  /// Unit vector from the target to the camera.
  Eigen::Vector3d offsetDirection() const;
  /// An orthonormal basis (e1, e2) of the plane normal to up (yaw 0 = the camera on the +e1 side).
  void horizontalBasis(Eigen::Vector3d* e1, Eigen::Vector3d* e2) const;
};

/// Free-flying camera: position, yaw and pitch about up; WASD-style moves in its own frame.
class FlyCamera {
 public:
  FlyCamera() = default;
  FlyCamera(const Eigen::Isometry3d& T_world_cam, const Eigen::Vector3d& up);

  Eigen::Isometry3d pose() const;
  /// Mouse look: yaw and pitch by dx / focal, dy / focal (drag right = turn right, drag down = look down).
  void look(double dx_px, double dy_px, double focal_px);
  /// Moves by (right, down, forward) metres in the camera's frame, keeping the orientation.
  void move(const Eigen::Vector3d& delta_in_cam);

  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Vector3d up = Eigen::Vector3d(0, -1, 0);
  double yaw = 0, pitch = 0;

 private:
  Eigen::Vector3d forward() const;
};

/// Follows the tracked camera from behind and above: the view sits at (0, -height, -back) in the tracked
/// camera's frame and looks at the point `ahead` metres in front of it, with the tracked camera's -y up.
struct FollowCamera {
  double back = 1.0, height = 0.4, ahead = 1.0;
  Eigen::Isometry3d pose(const Eigen::Isometry3d& T_world_tracked) const;
};

/// Intrinsics of a pane of pw x ph pixels with the vertical field of view of `camera` (the sequence's);
/// `camera` itself when the sizes agree (so a full-size pane is exactly the sequence's camera).
PinholeIntrinsics paneIntrinsics(const PinholeIntrinsics& camera, int pw, int ph);

}  // namespace geogs::viewer
