// The messages the tracker (orb_slam3/) publishes and the Gaussian mapper (gaussian_mapper/)
// consumes. This header is the whole contract between the two: neither includes the other.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <utility>
#include <vector>

#include "core/camera.h"
#include "core/image.h"

namespace geogs {

/// A 3D point of the sparse SLAM map, handed to the mapper to seed Gaussians.
struct MapPointSeed {
  uint64_t id = 0;
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
  Eigen::Vector3f color = Eigen::Vector3f::Zero();  ///< RGB in [0,1]
  /// Depth of the point in the keyframe that created it (metres); <= 0 if unknown.
  double depth_in_keyframe = 0.0;
};

/// One new keyframe. T_cam_world maps world points into the camera: point_in_cam = T_cam_world * point_in_world.
struct KeyframeMessage {
  uint64_t id = 0;
  double timestamp = 0.0;
  Eigen::Isometry3d T_cam_world = Eigen::Isometry3d::Identity();
  PinholeIntrinsics intrinsics;  ///< of the (undistorted) images below
  ImageRGB8 rgb;                 ///< 3 channels, undistorted
  ImageF depth;                  ///< metres, 0 = invalid, same size as rgb
  std::vector<MapPointSeed> new_points;
  /// Every ORB keypoint of the keyframe, undistorted, in the pixels of rgb/depth (Photo-SLAM seeds
  /// Gaussians from the depth at all of them). Empty when the producer has none (ground-truth feeder).
  std::vector<Eigen::Vector2f> keypoints;
  /// 255 where rgb/depth have a source pixel, 0 in the black border that undistortion leaves (the mapper
  /// masks its render there, as Photo-SLAM does); empty when the camera has no distortion.
  Image<uint8_t> undistortion_mask;
};

/// Keyframe poses changed after local bundle adjustment or loop closure.
struct KeyframePoseUpdate {
  std::vector<std::pair<uint64_t, Eigen::Isometry3d>> T_cam_world;  ///< (keyframe id, new pose)
  bool loop_closure = false;  ///< true when produced by loop correction / pose-graph optimisation
};

/// Receives what the tracker publishes. Implementations must be thread-safe: the tracker's local
/// mapping and loop-closing threads call these concurrently with tracking.
class KeyframeListener {
 public:
  virtual ~KeyframeListener() = default;
  virtual void onNewKeyframe(KeyframeMessage kf) = 0;
  virtual void onKeyframePosesChanged(KeyframePoseUpdate update) = 0;
  /// The tracker discarded its map (lost before it had enough keyframes) and starts a new one in a new
  /// world frame: every keyframe published so far, and what was built from them, is void. Keyframes
  /// published after this call belong to the new map. Default: nothing to drop.
  virtual void onMapReset() {}
};

}  // namespace geogs
