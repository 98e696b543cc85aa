// The shipped baseline files reproduce what Photo-SLAM's code does (HuajianUP/Photo-SLAM, src/
// gaussian_mapper.cpp and gaussian_model.cpp), each behaviour checked by driving the mapper (step API) on a
// generated scene with a shipped baseline file; the documented alternative key shows the other behaviour.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/error.h"
#include "datasets/synthetic_dataset.h"
#include "datasets/synthetic_motion.h"
#include "datasets/synthetic_scene.h"
#include "gaussian_mapper/gaussian_mapper.h"
#include "gaussian_mapper/mapper_options.h"
#include "gaussian_mapper/training_schedule.h"

using namespace geogs;
using namespace geogs::mapper;

namespace {

struct Scene {
  PinholeIntrinsics K;
  std::vector<Eigen::Isometry3d> T_world_cam;
  std::vector<ImageRGB8> rgb;
  std::vector<ImageF> depth;
};

const Scene& scene() {
  static const Scene s = [] {
    SyntheticOptions so;
    so.width = 128;
    so.height = 96;
    so.frames = 40;
    SyntheticRoom room(so.room, so.seed);
    Scene out;
    out.K = syntheticIntrinsics(so);
    out.T_world_cam = generateMotion(so.motion, so.frames, so.room.size, so.seed);
    std::vector<Eigen::Vector3d> centres;
    for (const auto& T : out.T_world_cam) centres.push_back(T.translation());
    room.clearAround(centres, so.clearance);
    for (int i = 0; i < so.frames; ++i) {
      ImageRGB8 rgb;
      ImageF depth, cosi;
      renderView(room, out.K, out.T_world_cam[static_cast<size_t>(i)], 1, &rgb, &depth, &cosi);
      out.rgb.push_back(std::move(rgb));
      out.depth.push_back(std::move(depth));
    }
    return out;
  }();
  return s;
}

/// A keyframe as the tracker publishes it: map points first seen in it (back-projected depth on a coarse
/// grid, ids unique per keyframe) and ORB-like keypoints (a finer grid, some on invalid depth).
KeyframeMessage slamKeyframe(int i, int* keypoints_with_depth = nullptr) {
  const Scene& s = scene();
  KeyframeMessage m;
  m.id = static_cast<uint64_t>(i);
  m.timestamp = i / 30.0;
  m.T_cam_world = s.T_world_cam[static_cast<size_t>(i)].inverse();
  m.intrinsics = s.K;
  m.rgb = s.rgb[static_cast<size_t>(i)];
  m.depth = s.depth[static_cast<size_t>(i)];
  int with_depth = 0;
  for (int v = 2; v < s.K.height; v += 5)
    for (int u = 3; u < s.K.width; u += 5) {
      m.keypoints.emplace_back(static_cast<float>(u), static_cast<float>(v));
      const float d = m.depth.at(u, v);
      if (d > 0) ++with_depth;
      if (u % 20 == 3 && v % 20 == 2 && d > 0) {
        MapPointSeed p;
        p.id = static_cast<uint64_t>(i) * 100000 + static_cast<uint64_t>(v * s.K.width + u);
        const Eigen::Vector3d ray((u - s.K.cx) / s.K.fx, (v - s.K.cy) / s.K.fy, 1.0);
        p.point_in_world = s.T_world_cam[static_cast<size_t>(i)] * (ray * d);
        const uint8_t* c = &m.rgb.at(u, v, 0);
        p.color = Eigen::Vector3f(c[0] / 255.f, c[1] / 255.f, c[2] / 255.f);
        p.depth_in_keyframe = d;
        m.new_points.push_back(p);
      }
    }
  if (keypoints_with_depth) *keypoints_with_depth = with_depth;
  return m;
}

/// The shipped synthetic baseline file, at full training resolution of this small scene and with the first
/// keyframes starting training at once (the behaviours under test are unchanged by both).
GaussianMapperOptions shippedBaseline() {
  GaussianMapperOptions o =
      loadGaussianMapperOptions(std::string(GEOGS_SOURCE_DIR) + "/cfg/gaussian_mapper/synthetic_baseline.yaml");
  o.training.resolution_scale = 1.0;
  o.training.deterministic = true;
  o.keyframes.min_num_initial_map_kfs = 2;
  o.seeding.min_map_points_per_batch = 1;
  return o;
}

}  // namespace

TEST(PhotoSlamBaseline, FirstDensityStepIsAtIteration100) {
  // Photo-SLAM reads densify_from_iter from a misspelt key, i.e. 0, and tests iteration > from.
  GaussianMapperOptions o = shippedBaseline();
  o.training.iterations_per_keyframe = 60;
  GaussianMapper mapper(o, torch::kCPU);
  for (int i : {0, 8}) mapper.pushKeyframe(slamKeyframe(i));
  mapper.processQueuedMessages();
  ASSERT_EQ(mapper.trainIterations(100), 100);
  EXPECT_EQ(mapper.stats().densify_steps, 0);  // scheduled by iteration 100, runs before the next one
  ASSERT_EQ(mapper.trainIterations(1), 1);
  EXPECT_EQ(mapper.stats().densify_steps, 1);
  // The intended 1000 would have waited.
  o.densification.densify_from_iter = 1000;
  GaussianMapper late(o, torch::kCPU);
  for (int i : {0, 8}) late.pushKeyframe(slamKeyframe(i));
  late.processQueuedMessages();
  late.trainIterations(101);
  EXPECT_EQ(late.stats().densify_steps, 0);
}

TEST(PhotoSlamBaseline, SceneExtentHasNoFloor) {
  // 1.1 x the largest camera-centre distance from their mean, computed at the initial mapping.
  const Scene& s = scene();
  GaussianMapperOptions o = shippedBaseline();
  const std::vector<int> kfs = {0, 8};
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int i : kfs) mean += s.T_world_cam[static_cast<size_t>(i)].translation() / kfs.size();
  double r = 0;
  for (int i : kfs) r = std::max(r, (s.T_world_cam[static_cast<size_t>(i)].translation() - mean).norm());
  ASSERT_LT(1.1 * r, 0.9);  // small: the old 1 m floor would bind
  GaussianMapper mapper(o, torch::kCPU);
  for (int i : kfs) mapper.pushKeyframe(slamKeyframe(i));
  mapper.processQueuedMessages();
  EXPECT_NEAR(mapper.sceneExtent(), 1.1 * r, 1e-9);
  o.training.min_scene_extent = 1.0;  // ours
  GaussianMapper floored(o, torch::kCPU);
  for (int i : kfs) floored.pushKeyframe(slamKeyframe(i));
  floored.processQueuedMessages();
  EXPECT_DOUBLE_EQ(floored.sceneExtent(), 1.0);
}

TEST(PhotoSlamBaseline, TrainingStartsAtMinNumInitialMapKfsUnlessStartedEarly) {
  // Photo-SLAM: no training before min_num_initial_map_kfs keyframes. Ours (keyframes.training_start_kfs): the
  // initial map and training from an earlier keyframe, the extent following Photo-SLAM's rule over the keyframes
  // so far up to its count, and then the value Photo-SLAM's own start fixes.
  const Scene& s = scene();
  const std::vector<int> kfs = {0, 4, 8, 12, 16};
  auto extentOf = [&](size_t n) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < n; ++k) mean += s.T_world_cam[static_cast<size_t>(kfs[k])].translation() / static_cast<double>(n);
    double r = 0;
    for (size_t k = 0; k < n; ++k) r = std::max(r, (s.T_world_cam[static_cast<size_t>(kfs[k])].translation() - mean).norm());
    return 1.1 * r;
  };
  GaussianMapperOptions o = shippedBaseline();
  o.keyframes.min_num_initial_map_kfs = 4;
  o.training.iterations_per_keyframe = 5;
  auto feed = [&](GaussianMapper& m, size_t k) {
    m.pushKeyframe(slamKeyframe(kfs[k]));
    m.processQueuedMessages();
    return m.runRemainingBudget();
  };
  GaussianMapper photo_slam(o, torch::kCPU);
  for (size_t k = 0; k < 3; ++k) EXPECT_EQ(feed(photo_slam, k), 0) << k;  // idle before the 4th keyframe
  EXPECT_EQ(feed(photo_slam, 3), 20);  // then the budget of all four
  const double frozen = photo_slam.sceneExtent();
  EXPECT_NEAR(frozen, extentOf(4), 1e-9);
  feed(photo_slam, 4);
  EXPECT_DOUBLE_EQ(photo_slam.sceneExtent(), frozen);

  o.keyframes.training_start_kfs = 2;
  GaussianMapper early(o, torch::kCPU);
  EXPECT_EQ(feed(early, 0), 0);
  EXPECT_EQ(feed(early, 1), 10);  // trains from the 2nd keyframe on
  EXPECT_NEAR(early.sceneExtent(), extentOf(2), 1e-9);
  EXPECT_EQ(feed(early, 2), 5);
  EXPECT_NEAR(early.sceneExtent(), extentOf(3), 1e-9);
  feed(early, 3);
  EXPECT_NEAR(early.sceneExtent(), frozen, 1e-9);  // Photo-SLAM's own value from its count on
  feed(early, 4);
  EXPECT_NEAR(early.sceneExtent(), frozen, 1e-9);
  EXPECT_GT(extentOf(5), frozen + 1e-3);  // the 5th keyframe would have moved it
  EXPECT_EQ(early.iteration(), photo_slam.iteration());  // a fixed budget: the same iterations in all

  o.keyframes.training_start_kfs = 5;
  EXPECT_THROW(o.Check(), InputError);
}

TEST(PhotoSlamBaseline, BigPointPruneNeverRunsInsideTheDensificationWindow) {
  for (const char* f : {"synthetic", "tum", "sevenscenes", "replica"}) {
    const GaussianMapperOptions o = loadGaussianMapperOptions(std::string(GEOGS_SOURCE_DIR) + "/cfg/gaussian_mapper/" +
                                                              f + "_baseline.yaml");
    const TrainingSchedule sch(o);
    for (int64_t it = o.densification.densification_interval; it < o.densification.densify_until_iter;
         it += o.densification.densification_interval) {
      ASSERT_TRUE(sch.densify(it)) << f << " " << it;
      const DensityControlOptions c = sch.densityControl(it);
      ASSERT_EQ(c.max_screen_size, 0.0) << f << " iteration " << it;
      ASSERT_EQ(c.max_world_size_factor, 0.0) << f << " iteration " << it;
    }
  }
}

TEST(PhotoSlamBaseline, SeedInsertionZeroesEveryGaussiansStatistics) {
  for (bool keep : {false, true}) {
    GaussianMapperOptions o = shippedBaseline();
    o.densification.keep_stats_on_insertion = keep;
    o.seeding.depth_cache_keyframes = 1;  // every keyframe's depth seeds are inserted at once
    GaussianMapper mapper(o, torch::kCPU);
    for (int i : {0, 8}) mapper.pushKeyframe(slamKeyframe(i));
    mapper.processQueuedMessages();
    mapper.trainIterations(30);
    const int64_t n_before = mapper.model().size();
    const torch::Tensor accum_before = mapper.model().gradAccum().clone();
    ASSERT_GT(accum_before.abs().sum().item<double>(), 0.0);
    mapper.pushKeyframe(slamKeyframe(16));
    mapper.processQueuedMessages();
    ASSERT_GT(mapper.model().size(), n_before);
    const torch::Tensor old_rows = mapper.model().gradAccum().narrow(0, 0, n_before);
    if (!keep) {
      EXPECT_EQ(mapper.model().gradAccum().abs().sum().item<double>(), 0.0);
      EXPECT_EQ(mapper.model().gradDenom().abs().sum().item<double>(), 0.0);
      EXPECT_EQ(mapper.model().maxRadii2D().abs().sum().item<double>(), 0.0);
    } else {
      EXPECT_TRUE(torch::equal(old_rows, accum_before));
    }
  }
}

TEST(PhotoSlamBaseline, DepthSeedsComeFromEveryKeypointWithValidDepth) {
  GaussianMapperOptions o = shippedBaseline();
  o.seeding.depth_cache_keyframes = 1;
  GaussianMapper mapper(o, torch::kCPU);
  for (int i : {0, 8}) mapper.pushKeyframe(slamKeyframe(i));
  mapper.processQueuedMessages();
  // The initial map is the first keyframes' map points only.
  const size_t initial_points = slamKeyframe(0).new_points.size() + slamKeyframe(8).new_points.size();
  EXPECT_EQ(mapper.model().size(), static_cast<int64_t>(initial_points));
  int with_depth = 0;
  KeyframeMessage kf = slamKeyframe(16, &with_depth);
  const int64_t points = static_cast<int64_t>(kf.new_points.size());
  ASSERT_GT(with_depth, points);
  const int64_t before = mapper.model().size();
  mapper.pushKeyframe(std::move(kf));
  mapper.processQueuedMessages();
  EXPECT_EQ(mapper.model().size() - before, points + with_depth);  // map points + depth at all keypoints
  // The counters say where the Gaussians came from: no depth seeds before the initial map.
  EXPECT_EQ(mapper.stats().map_point_seeds, static_cast<int64_t>(initial_points) + points);
  EXPECT_EQ(mapper.stats().depth_seeds, with_depth);

  // Ours: depth only where the new map points project, and the first keyframes' depth joins the initial map.
  o.seeding.depth_at_map_point_projections = true;
  o.seeding.depth_seeds_before_initial_mapping = true;
  GaussianMapper ours(o, torch::kCPU);
  for (int i : {0, 8}) ours.pushKeyframe(slamKeyframe(i));
  ours.processQueuedMessages();
  EXPECT_EQ(ours.model().size(), static_cast<int64_t>(2 * initial_points));
  const int64_t before_ours = ours.model().size();
  ours.pushKeyframe(slamKeyframe(16));
  ours.processQueuedMessages();
  EXPECT_EQ(ours.model().size() - before_ours, 2 * points);
}

TEST(PhotoSlamBaseline, ADensityControlIterationTakesNoOptimizerStep) {
  // Photo-SLAM densifies before the step and its densified tensors have no gradient: iteration 100's step
  // does nothing. The map after iteration 100 is then the map after iteration 99.
  for (bool step : {false, true}) {
    GaussianMapperOptions o = shippedBaseline();
    o.densification.step_on_densify_iteration = step;
    GaussianMapper mapper(o, torch::kCPU);
    for (int i : {0, 8}) mapper.pushKeyframe(slamKeyframe(i));
    mapper.processQueuedMessages();
    mapper.trainIterations(99);
    const torch::Tensor means99 = mapper.model().means().detach().clone();
    mapper.trainIterations(1);  // iteration 100 schedules the density step
    const torch::Tensor means100 = mapper.model().means().detach().clone();
    EXPECT_EQ(torch::equal(means99, means100), !step) << "step_on_densify_iteration " << step;
    mapper.trainIterations(1);  // iteration 101: ordinary
    EXPECT_EQ(mapper.stats().densify_steps, 1);
  }
}
