#include "system/gt_feeder.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"

namespace geogs::system {

const char* toString(GtSeeding seeding) { return seeding == GtSeeding::kOrb ? "orb" : "grid"; }

void GtFeederOptions::Check() const {
  const char* s = "GtFeederOptions";
  GEOGS_CHECK_OPTION(s, *this, keyframe_every, keyframe_every >= 1, ">= 1");
  GEOGS_CHECK_OPTION(s, *this, seed_stride, seed_stride >= 0, ">= 0 (0 = no seeds)");
  GEOGS_CHECK_OPTION(s, *this, voxel_size_m, std::isfinite(voxel_size_m) && voxel_size_m >= 0,
                     "finite and >= 0 (0 disables de-duplication)");
  GEOGS_CHECK_OPTION(s, *this, min_depth_m, std::isfinite(min_depth_m) && min_depth_m >= 0, "finite and >= 0");
  GEOGS_CHECK_OPTION(s, *this, max_depth_m, std::isfinite(max_depth_m) && max_depth_m > min_depth_m,
                     "finite and > min_depth_m");
  GEOGS_CHECK_OPTION(s, *this, th_depth_m, std::isfinite(th_depth_m) && th_depth_m > 0,
                     "finite and > 0 (Stereo.ThDepth x the camera file's baseline)");
  GEOGS_CHECK_OPTION(s, *this, max_points_new_keyframe, max_points_new_keyframe >= 0, ">= 0");
}


size_t GtKeyframeFeeder::VoxelHash::operator()(const Eigen::Vector3i& v) const {
  // The classic spatial-hash primes of Teschner et al. 2003 ("Optimized Spatial Hashing").
  return (static_cast<size_t>(static_cast<uint32_t>(v.x())) * 73856093u) ^
         (static_cast<size_t>(static_cast<uint32_t>(v.y())) * 19349663u) ^
         (static_cast<size_t>(static_cast<uint32_t>(v.z())) * 83492791u);
}

GtKeyframeFeeder::GtKeyframeFeeder(GtFeederOptions options, KeypointDetector detector)
    : options_(options), detector_(std::move(detector)) {
  options_.Check();
  if (options_.seeding == GtSeeding::kOrb && !detector_)
    throwInputError("GtFeederOptions", "seeding", "orb", "needs a keypoint detector (the tracker's ORB extractor)");
}

void GtKeyframeFeeder::addPoint(KeyframeMessage* kf, const Eigen::Isometry3d& T_world_cam, double u, double v,
                                double d) {
  const PinholeIntrinsics& k = kf->intrinsics;
  // Back-projection p_c = d K^{-1} [u v 1]^T (paper Eq. for p_{c,i}); p_w = T_world_cam p_c.
  const Eigen::Vector3d point_in_cam(d * (u - k.cx) / k.fx, d * (v - k.cy) / k.fy, d);
  const Eigen::Vector3d point_in_world = T_world_cam * point_in_cam;
  if (options_.voxel_size_m > 0) {
    const Eigen::Vector3i voxel = (point_in_world / options_.voxel_size_m).array().floor().cast<int>();
    if (!seeded_voxels_.insert(voxel).second) return;
  }
  const int px = std::clamp(static_cast<int>(std::lround(u)), 0, k.width - 1);
  const int py = std::clamp(static_cast<int>(std::lround(v)), 0, k.height - 1);
  MapPointSeed seed;
  seed.id = next_point_id_++;
  seed.point_in_world = point_in_world;
  seed.color = Eigen::Vector3f(kf->rgb.at(px, py, 0), kf->rgb.at(px, py, 1), kf->rgb.at(px, py, 2)) / 255.0f;
  seed.depth_in_keyframe = d;
  kf->new_points.push_back(seed);
}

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

  if (options_.seeding == GtSeeding::kOrb) {
    kf.keypoints = detector_(kf.rgb);
    seedAtKeypoints(&kf, T_world_cam);
    return kf;
  }
  const int s = options_.seed_stride;
  if (s == 0) return kf;
  for (int v = s / 2; v < k.height; v += s)
    for (int u = s / 2; u < k.width; u += s)
      if (validDepth(kf.depth.at(u, v))) addPoint(&kf, T_world_cam, u, v, kf.depth.at(u, v));
  return kf;
}

void GtKeyframeFeeder::seedAtKeypoints(KeyframeMessage* kf, const Eigen::Isometry3d& T_world_cam) {
  const PinholeIntrinsics& k = kf->intrinsics;
  // ORB-SLAM3's RGB-D keyframe: points at the keypoints with depth, closest first, all of those nearer than
  // ThDepth and at least max_points_new_keyframe of the closest.
  std::vector<std::pair<double, size_t>> by_depth;
  for (size_t i = 0; i < kf->keypoints.size(); ++i) {
    const Eigen::Vector2f& p = kf->keypoints[i];
    const int px = static_cast<int>(std::lround(p.x())), py = static_cast<int>(std::lround(p.y()));
    if (px < 0 || py < 0 || px >= k.width || py >= k.height) continue;
    const double d = kf->depth.at(px, py);
    if (validDepth(d)) by_depth.emplace_back(d, i);
  }
  std::sort(by_depth.begin(), by_depth.end());
  int n_points = 0;
  for (const auto& [d, i] : by_depth) {
    addPoint(kf, T_world_cam, kf->keypoints[i].x(), kf->keypoints[i].y(), d);
    ++n_points;
    if (d > options_.th_depth_m && n_points > options_.max_points_new_keyframe) break;
  }
}

bool GtKeyframeFeeder::validDepth(double d) const {
  return std::isfinite(d) && d > options_.min_depth_m && d < options_.max_depth_m;
}

}  // namespace geogs::system
