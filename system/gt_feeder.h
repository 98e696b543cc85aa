// Mapping-only mode (--gt-poses): turns a dataset's frames with
// ground-truth poses into the same KeyframeMessages the tracker publishes, so the Gaussian mapper
// can be measured without tracking noise.
//
// Every k-th frame becomes a keyframe, seeded as the SLAM mode seeds it (GtSeeding::kOrb, the default): the
// tracker's ORB extractor on the keyframe's (undistorted) image gives its keypoints, all of which travel in the
// message (the mapper seeds depth at each, as Photo-SLAM does), and "map points" follow ORB-SLAM3's RGB-D
// keyframe rule: every keypoint with depth below ThDepth and at least the 100 closest (Tracking::
// CreateNewKeyFrame). A voxel set over the world keeps a point out when an earlier keyframe already seeded its
// voxel, as ORB-SLAM3 matches an existing point there instead of creating one; what the tracker would have
// created as well is then handed over once. GtSeeding::kGrid is the older rule: depth back-projected on a pixel
// grid, no keypoints.
#pragma once

#include <cstddef>  // size_t for core/image.h

#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>
#include <unordered_set>

#include "core/camera.h"
#include "core/image.h"
#include "core/keyframe_messages.h"
#include "core/rgbd.h"

namespace geogs::system {

enum class GtSeeding { kOrb, kGrid };
const char* toString(GtSeeding seeding);  ///< "orb", "grid"

struct GtFeederOptions {
  GtSeeding seeding = GtSeeding::kOrb;
  /// kOrb: ORB-SLAM3's close/far depth threshold (metres): Stereo.ThDepth x the camera file's baseline, set by
  /// the system from that file; 3.2 = 40 x 0.08 m, the value of ORB-SLAM3's Kinect / TUM files.
  double th_depth_m = 3.2;
  /// kOrb: at least this many of the closest keypoints become points (ORB-SLAM3's 100).
  int max_points_new_keyframe = 100;
  /// Every k-th frame (frame index % k == 0) is a keyframe. 10 ~ ORB-SLAM3's keyframe rate on
  /// hand-held 30 Hz RGB-D sequences.
  int keyframe_every = 10;
  /// kGrid: seed pixels lie on a grid with this stride (centre of each stride x stride cell). 8 gives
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

/// Keypoints (undistorted pixel coordinates) of an undistorted RGB image: the tracker's ORB extractor, set by
/// the system layer (this layer does not depend on the tracker).
using KeypointDetector = std::function<std::vector<Eigen::Vector2f>(const ImageRGB8& rgb)>;

class GtKeyframeFeeder {
 public:
  /// kOrb needs `detector`; throws InputError naming the option otherwise.
  explicit GtKeyframeFeeder(GtFeederOptions options, KeypointDetector detector = nullptr);

  /// Offers frame `frame_index` with its ground-truth pose T_world_cam. Returns a keyframe message
  /// (undistorted, with seeds) for every k-th frame, nullopt otherwise. Throws InputError when the
  /// images and intrinsics disagree in size, or the pose is not finite.
  std::optional<KeyframeMessage> offer(int64_t frame_index, double timestamp, const Eigen::Isometry3d& T_world_cam,
                                       const PinholeIntrinsics& intrinsics, const ImageRGB8& rgb,
                                       const ImageF& depth);

  /// kOrb's map points for a keyframe that has its (undistorted) images, intrinsics and keypoints already: appended
  /// to kf->new_points by ORB-SLAM3's rule, one per world voxel over everything this feeder has seeded (a replay
  /// applies it to a recorded keyframe's own keypoints). `seeding` governs offer() only: this is the ORB rule always.
  void seedAtKeypoints(KeyframeMessage* kf, const Eigen::Isometry3d& T_world_cam);

  uint64_t keyframesEmitted() const { return next_keyframe_id_; }
  uint64_t seedsEmitted() const { return next_point_id_; }

 private:
  struct VoxelHash {
    size_t operator()(const Eigen::Vector3i& v) const;
  };
  struct VoxelEq {
    bool operator()(const Eigen::Vector3i& a, const Eigen::Vector3i& b) const { return a == b; }
  };
  /// Seeds a point at pixel (u, v) with depth d unless its world voxel is seeded already.
  void addPoint(KeyframeMessage* kf, const Eigen::Isometry3d& T_world_cam, double u, double v, double d);
  bool validDepth(double d) const;  ///< finite and within (min_depth_m, max_depth_m)
  GtFeederOptions options_;
  KeypointDetector detector_;
  uint64_t next_keyframe_id_ = 0;
  uint64_t next_point_id_ = 0;
  std::unordered_set<Eigen::Vector3i, VoxelHash, VoxelEq> seeded_voxels_;
};

}  // namespace geogs::system
