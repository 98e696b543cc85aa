// Mapping-only mode (--gt-poses, issue 5 "Hand-off from tracking"): turns a dataset's frames with
// ground-truth poses into the same KeyframeMessages the tracker publishes, so the Gaussian mapper
// can be measured without tracking noise.
//
// Every k-th frame becomes a keyframe. In place of ORB-SLAM3's new map points, the keyframe's depth
// is back-projected on a pixel grid; a voxel set over the world keeps seeds that fall into a voxel
// already seeded by an earlier keyframe out, mirroring that ORB-SLAM3 publishes each map point once
// (only the points a keyframe newly creates).
#pragma once

#include <cstddef>  // size_t for core/image.h

#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <unordered_set>

#include "core/camera.h"
#include "core/image.h"
#include "core/keyframe_messages.h"
#include "core/rgbd.h"

namespace geogs::system {

struct GtFeederOptions {
  /// Every k-th frame (frame index % k == 0) is a keyframe. 10 ~ ORB-SLAM3's keyframe rate on
  /// hand-held 30 Hz RGB-D sequences.
  int keyframe_every = 10;
  /// Seed pixels lie on a grid with this stride (centre of each stride x stride cell). 8 gives
  /// 4800 candidates at 640x480, the order of ORB-SLAM3's per-keyframe point count (1000-2000
  /// features, RGB-D creates points at most of them) times a few. 0 = no seeds: keyframes carry no
  /// points and the mapper seeds from its own depth grid (SeedingOptions::depth_grid_stride).
  int seed_stride = 8;
  /// World voxel edge (metres) for the de-duplication set; 0 disables de-duplication. 0.02 m is
  /// the grid spacing seed_stride 8 yields at 1.5 m depth with f = 585 px (8 * 1.5 / 585).
  double voxel_size_m = 0.02;
  /// Depth range of valid seeds (metres). Kinect-class sensors are unreliable below ~0.3 m and far
  /// beyond ~8 m; 0.1 / 10 only reject obviously invalid samples and leave the rest to the sensor.
  double min_depth_m = 0.1;
  double max_depth_m = 10.0;

  /// Throws InputError("GtFeederOptions: <field> = <value>: must be ...").
  void Check() const;
};

/// core/rgbd.h's undistortion, also here so that code of this layer finds it unqualified.
using geogs::undistortRgbd;

class GtKeyframeFeeder {
 public:
  explicit GtKeyframeFeeder(GtFeederOptions options);

  /// Offers frame `frame_index` with its ground-truth pose T_world_cam. Returns a keyframe message
  /// (undistorted, with seeds) for every k-th frame, nullopt otherwise. Throws InputError when the
  /// images and intrinsics disagree in size, or the pose is not finite.
  std::optional<KeyframeMessage> offer(int64_t frame_index, double timestamp, const Eigen::Isometry3d& T_world_cam,
                                       const PinholeIntrinsics& intrinsics, const ImageRGB8& rgb,
                                       const ImageF& depth);

  uint64_t keyframesEmitted() const { return next_keyframe_id_; }
  uint64_t seedsEmitted() const { return next_point_id_; }

 private:
  struct VoxelHash {
    size_t operator()(const Eigen::Vector3i& v) const;
  };
  struct VoxelEq {
    bool operator()(const Eigen::Vector3i& a, const Eigen::Vector3i& b) const { return a == b; }
  };
  GtFeederOptions options_;
  uint64_t next_keyframe_id_ = 0;
  uint64_t next_point_id_ = 0;
  std::unordered_set<Eigen::Vector3i, VoxelHash, VoxelEq> seeded_voxels_;
};

}  // namespace geogs::system
