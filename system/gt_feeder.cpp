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

PinholeIntrinsics undistortRgbd(const PinholeIntrinsics& k, ImageRGB8& rgb, ImageF& depth) {
  PinholeIntrinsics out = k;
  out.dist = {0, 0, 0, 0, 0};
  if (!k.hasDistortion()) return out;
  const double k1 = k.dist[0], k2 = k.dist[1], p1 = k.dist[2], p2 = k.dist[3], k3 = k.dist[4];
  const int w = rgb.width(), h = rgb.height();
  ImageRGB8 rgb_u(w, h, 3, 0);
  ImageF depth_u(depth.empty() ? 0 : w, depth.empty() ? 0 : h, 1, 0.0f);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      // Normalised undistorted coordinates, then the forward (Brown-Conrady) distortion.
      const double x = (u - k.cx) / k.fx, y = (v - k.cy) / k.fy;
      const double r2 = x * x + y * y;
      const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
      const double xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
      const double yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
      const double su = k.fx * xd + k.cx, sv = k.fy * yd + k.cy;
      if (!(su >= 0 && sv >= 0 && su <= w - 1 && sv <= h - 1)) continue;
      const int u0 = std::min(static_cast<int>(su), w - 2 < 0 ? 0 : w - 2);
      const int v0 = std::min(static_cast<int>(sv), h - 2 < 0 ? 0 : h - 2);
      const double fu = su - u0, fv = sv - v0;
      const int u1 = std::min(u0 + 1, w - 1), v1 = std::min(v0 + 1, h - 1);
      for (int c = 0; c < 3; ++c) {
        const double val = (1 - fu) * (1 - fv) * rgb.at(u0, v0, c) + fu * (1 - fv) * rgb.at(u1, v0, c) +
                           (1 - fu) * fv * rgb.at(u0, v1, c) + fu * fv * rgb.at(u1, v1, c);
        rgb_u.at(u, v, c) = static_cast<uint8_t>(std::lround(std::min(255.0, std::max(0.0, val))));
      }
      if (!depth.empty()) depth_u.at(u, v) = depth.at(static_cast<int>(std::lround(su)), static_cast<int>(std::lround(sv)));
    }
  }
  rgb = std::move(rgb_u);
  if (!depth.empty()) depth = std::move(depth_u);
  return out;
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
  kf.intrinsics = undistortRgbd(intrinsics, kf.rgb, kf.depth);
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
