#include "gaussian_mapper/warm_up.h"

#include <chrono>
#include <cmath>
#include <vector>

#include "gaussian_mapper/gaussian_mapper.h"
#include "gaussian_mapper/mapper_outputs.h"

namespace geogs::mapper {
namespace {

constexpr int kWidth = 320, kHeight = 240;
constexpr double kFocal = 260.0;     // ~63 deg horizontal field of view, like the RGB-D datasets' cameras
constexpr double kPlaneDepth = 2.0;  // metres: the world plane z = 2, seen by cameras looking along +z

Eigen::Vector3f textureAt(double x, double y) {
  // Smooth, non-repeating over the views: every keyframe sees the same colours at the same world points.
  return {static_cast<float>(0.5 + 0.4 * std::sin(8.0 * x)), static_cast<float>(0.5 + 0.4 * std::sin(8.0 * y)),
          static_cast<float>(0.5 + 0.4 * std::sin(5.0 * (x + y)))};
}

/// Keyframe k: camera at (0.05 k, 0.02 k, 0), axes of the world, over the textured plane; keypoints on a
/// 40x30 grid of its pixels (8 px apart, ~6 cm on the plane), map points at every other one of them (ids
/// unique across keyframes).
KeyframeMessage planeKeyframe(int k) {
  KeyframeMessage kf;
  kf.id = static_cast<uint64_t>(k);
  kf.timestamp = 0.1 * k;
  const Eigen::Vector3d camera_in_world(0.05 * k, 0.02 * k, 0.0);
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  T_world_cam.translation() = camera_in_world;
  kf.T_cam_world = T_world_cam.inverse();
  kf.intrinsics.width = kWidth;
  kf.intrinsics.height = kHeight;
  kf.intrinsics.fx = kf.intrinsics.fy = kFocal;
  kf.intrinsics.cx = kWidth / 2.0;
  kf.intrinsics.cy = kHeight / 2.0;
  kf.rgb = ImageRGB8(kWidth, kHeight, 3);
  kf.depth = ImageF(kWidth, kHeight, 1, static_cast<float>(kPlaneDepth));
  for (int v = 0; v < kHeight; ++v) {
    for (int u = 0; u < kWidth; ++u) {
      const double x = camera_in_world.x() + (u - kf.intrinsics.cx) / kFocal * kPlaneDepth;
      const double y = camera_in_world.y() + (v - kf.intrinsics.cy) / kFocal * kPlaneDepth;
      const Eigen::Vector3f c = textureAt(x, y);
      for (int ch = 0; ch < 3; ++ch) kf.rgb.at(u, v, ch) = static_cast<uint8_t>(std::lround(255.0f * c[ch]));
    }
  }
  for (int j = 0; j < 30; ++j) {
    for (int i = 0; i < 40; ++i) {
      const double u = 4.0 + 8.0 * i, v = 4.0 + 8.0 * j;
      kf.keypoints.emplace_back(static_cast<float>(u), static_cast<float>(v));
      if (i % 2 != 0 || j % 2 != 0) continue;  // map points twice as sparse: k-NN scales of two sizes
      MapPointSeed p;
      p.id = static_cast<uint64_t>(k) * 10000 + static_cast<uint64_t>(j * 40 + i);
      p.point_in_world = T_world_cam * Eigen::Vector3d((u - kf.intrinsics.cx) / kFocal * kPlaneDepth,
                                                       (v - kf.intrinsics.cy) / kFocal * kPlaneDepth, kPlaneDepth);
      p.color = textureAt(p.point_in_world.x(), p.point_in_world.y());
      p.depth_in_keyframe = kPlaneDepth;
      kf.new_points.push_back(p);
    }
  }
  return kf;
}

}  // namespace

WarmUpSummary warmUpMapperKernels(const GaussianMapperOptions& options, const torch::Device& device) {
  const auto t0 = std::chrono::steady_clock::now();
  GaussianMapperOptions o = options;
  // The loop's code paths, not its schedule: train at once, run every structural step within a few
  // iterations, and let every Gaussian a view saw clone (first pass) or split (second pass).
  o.keyframes.min_num_initial_map_kfs = 1;
  o.training.budget = IterationBudget::kFixedPerKeyframe;
  o.training.iterations_per_keyframe = 6;
  o.training.deterministic = false;  // no global seeding: the caller's generators are left as they are
  o.training.max_iterations_per_second = 0.0;
  o.training.cuda_warm_up = false;
  o.densification.densify_from_iter = 0;
  // Three density-control steps (iterations 3, 6, 9: every seen Gaussian clones or splits, so at most 8x)
  // and ED at 4, 8, 12, 16: enough for every kernel, few enough Gaussians for a quick CPU run in the tests.
  o.densification.densify_until_iter = 10;
  o.densification.densification_interval = 3;
  o.densification.densify_grad_threshold = 1e-12;
  o.error_guided.period = 4;
  o.output.profile_stages = false;
  // Clone or split is decided by size against percent_dense x extent, and the seeds' sizes depend on the
  // scale rule: one pass where the bound (0.1 x 100 m) is above every seed, one where it (1e-6 x 1 m) is
  // below every seed.
  o.training.min_scene_extent = 100.0;
  o.densification.percent_dense = 0.1;
  GaussianMapperOptions split = o;
  split.training.min_scene_extent = 1.0;
  split.densification.percent_dense = 1e-6;
  WarmUpSummary out;
  for (const GaussianMapperOptions* pass : {&o, &split}) {
    GaussianMapper scratch(*pass, device);
    for (int k = 0; k < 3; ++k) {
      scratch.pushKeyframe(planeKeyframe(k));
      scratch.processQueuedMessages();
      scratch.runRemainingBudget();
    }
    out.passes.push_back(scratch.stats());
  }
  // Synchronises first: all the queued work (and the loading it triggers) is done here, not in the caller's first
  // steps. The scratch maps are gone; the peak the run reports (peak_gpu_memory_bytes) is its own map's.
  resetPeakCudaBytes(device);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace geogs::mapper
