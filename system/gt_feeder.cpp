#include "system/gt_feeder.h"

#include <cmath>
#include <string>

#include "core/error.h"

namespace geogs::system {

void GtFeederOptions::Check() const {
  const char* s = "GtFeederOptions";
  GEOGS_CHECK_OPTION(s, *this, keyframe_every, keyframe_every >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, seed_stride, seed_stride >= 0, ">= 0 (0 = no seeds)");
  GEOGS_CHECK_OPTION(s, *this, voxel_size_m, std::isfinite(voxel_size_m) && voxel_size_m >= 0,
                     "finite and >= 0 (0 disables de-duplication)");
  GEOGS_CHECK_OPTION(s, *this, min_depth_m, std::isfinite(min_depth_m) && min_depth_m >= 0, "finite and >= 0");
  GEOGS_CHECK_OPTION(s, *this, max_depth_m, std::isfinite(max_depth_m) && max_depth_m > min_depth_m,
                     "finite and > min_depth_m");
}


size_t GtKeyframeFeeder::VoxelHash::operator()(const Eigen::Vector3i& v) const {
  // The classic spatial-hash primes of Teschner et al. 2003 ("Optimized Spatial Hashing").
  return (static_cast<size_t>(static_cast<uint32_t>(v.x())) * 73856093u) ^
         (static_cast<size_t>(static_cast<uint32_t>(v.y())) * 19349663u) ^
         (static_cast<size_t>(static_cast<uint32_t>(v.z())) * 83492791u);
}

GtKeyframeFeeder::GtKeyframeFeeder(GtFeederOptions options) : options_(options) { options_.Check(); }

std::optional<KeyframeMessage> GtKeyframeFeeder::offer(int64_t frame_index, double timestamp,
                                                       const Eigen::Isometry3d& T_world_cam,
                                                       const PinholeIntrinsics& intrinsics, const ImageRGB8& rgb,
                                                       const ImageF& depth) {
  if (frame_index % options_.keyframe_every != 0) return std::nullopt;
  const std::string where = "frame " + std::to_string(frame_index);
  intrinsics.check(where + " intrinsics");
  if (rgb.width() != intrinsics.width || rgb.height() != intrinsics.height || rgb.channels() != 3)
    throwInputError(where, "rgb size", std::to_string(rgb.width()) + "x" + std::to_string(rgb.height()) + "x" +
                                           std::to_string(rgb.channels()),
                    "must be " + std::to_string(intrinsics.width) + "x" + std::to_string(intrinsics.height) + "x3");
  if (depth.width() != rgb.width() || depth.height() != rgb.height() || depth.channels() != 1)
    throwInputError(where, "depth size", std::to_string(depth.width()) + "x" + std::to_string(depth.height()),
                    "must match the rgb image, 1 channel");
  if (!T_world_cam.matrix().allFinite()) throwInputError(where, "T_world_cam", "non-finite", "must be finite");

  KeyframeMessage kf;
  kf.id = next_keyframe_id_++;
  kf.timestamp = timestamp;
  kf.T_cam_world = T_world_cam.inverse();
  kf.rgb = rgb;
  kf.depth = depth;
  kf.intrinsics = undistortRgbd(intrinsics, kf.rgb, kf.depth, &kf.undistortion_mask);
  const PinholeIntrinsics& k = kf.intrinsics;

  const int s = options_.seed_stride;
  if (s == 0) return kf;
  for (int v = s / 2; v < k.height; v += s) {
    for (int u = s / 2; u < k.width; u += s) {
      const double d = kf.depth.at(u, v);
      if (!(std::isfinite(d) && d > options_.min_depth_m && d < options_.max_depth_m)) continue;
      // Back-projection p_c = d K^{-1} [u v 1]^T (paper Eq. for p_{c,i}); p_w = T_world_cam p_c.
      const Eigen::Vector3d point_in_cam(d * (u - k.cx) / k.fx, d * (v - k.cy) / k.fy, d);
      const Eigen::Vector3d point_in_world = T_world_cam * point_in_cam;
      if (options_.voxel_size_m > 0) {
        const Eigen::Vector3i voxel = (point_in_world / options_.voxel_size_m).array().floor().cast<int>();
        if (!seeded_voxels_.insert(voxel).second) continue;
      }
      MapPointSeed seed;
      seed.id = next_point_id_++;
      seed.point_in_world = point_in_world;
      seed.color = Eigen::Vector3f(kf.rgb.at(u, v, 0), kf.rgb.at(u, v, 1), kf.rgb.at(u, v, 2)) / 255.0f;
      seed.depth_in_keyframe = d;
      kf.new_points.push_back(seed);
    }
  }
  return kf;
}

}  // namespace geogs::system
