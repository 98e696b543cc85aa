// Unit tests of the system layer's core-only parts: command line, summary.json, peak memory,
// realtime pacing, Ctrl-C flag, and the ground-truth keyframe feeder (mapping-only mode).
#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <csignal>
#include <cstring>
#include <random>
#include <set>
#include <vector>

#include "tests/support/input_error.h"
#include "core/error.h"
#include "system/gt_feeder.h"
#include "system/pacing.h"
#include "system/run_args.h"
#include "system/run_stats.h"
#include "system/stop_signal.h"
#include "tests/support/intrinsics.h"

using namespace geogs;
using namespace geogs::system;

namespace {

using geogs::test::inputErrorOf;

}  // namespace

TEST(RunArgs, ParsesPositionalsAndFlags) {
  RunArgs a = parseRunArgs({"cam.yaml", "map.yaml", "seq", "out", "--association", "assoc.txt", "--realtime",
                            "--deterministic", "--gt-poses", "--device", "cuda", "--max-frames", "25",
                            "--keyframe-every", "5", "--seed-stride", "4", "--iterations-per-keyframe", "200",
                            "--quiet"});
  EXPECT_EQ(a.camera_yaml, "cam.yaml");
  EXPECT_EQ(a.mapper_yaml, "map.yaml");
  EXPECT_EQ(a.sequence_dir, "seq");
  EXPECT_EQ(a.output_dir, "out");
  ASSERT_TRUE(a.association.has_value());
  EXPECT_EQ(*a.association, "assoc.txt");
  EXPECT_TRUE(a.realtime && a.deterministic && a.gt_poses && a.quiet);
  EXPECT_FALSE(a.no_mapping);
  EXPECT_EQ(a.device, "cuda");
  EXPECT_EQ(a.max_frames, 25);
  EXPECT_EQ(a.keyframe_every, 5);
  EXPECT_EQ(a.seed_stride, 4);
  EXPECT_EQ(a.iterations_per_keyframe, 200);
}

TEST(RunArgs, MapperOverridesKeepTheCommandLineOrder) {
  RunArgs a = parseRunArgs({"c", "m", "s", "o", "--set", "training.seed=3", "--iterations-per-keyframe", "200",
                            "--profile", "--set", "training.iterations_per_keyframe=50"});
  // The older flags are the assignments they stand for, at their place: the last --set wins over them.
  const std::vector<std::string> expected = {"training.seed=3", "training.budget=fixed_per_keyframe",
                                             "training.iterations_per_keyframe=200", "output.profile_stages=true",
                                             "training.iterations_per_keyframe=50"};
  EXPECT_EQ(a.mapper_overrides, expected);
  EXPECT_TRUE(parseRunArgs({"c", "m", "s", "o"}).mapper_overrides.empty());
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--set"}); }).find("--set"), std::string::npos);
  bool help = false;
  EXPECT_TRUE(parseRunArgs({"--help-mapper"}, &help).help_mapper);
  EXPECT_TRUE(help);
  help = false;
  EXPECT_TRUE(parseRunArgs({"--help-camera"}, &help).help_camera);
  EXPECT_TRUE(help);
}

TEST(RunArgs, SetSendsCameraFileKeysToTheCameraFile) {
  // ORB-SLAM3's names (and ORB-SLAM2's aliases) are camera-file keys; everything else is the mapper's to read.
  RunArgs a = parseRunArgs({"c", "m", "s", "o", "--set", "ORBextractor.nFeatures=2000", "--set", "training.seed=3",
                            "--set", "Camera.fx=500", "--set", "Camera1.fx=510", "--set", "trainig.sed=1"});
  EXPECT_EQ(a.camera_overrides, (std::vector<std::string>{"ORBextractor.nFeatures=2000", "Camera.fx=500",
                                                          "Camera1.fx=510"}));
  EXPECT_EQ(a.mapper_overrides, (std::vector<std::string>{"training.seed=3", "trainig.sed=1"}));
}

TEST(RunArgs, DefaultsMatchDocumentation) {
  RunArgs a = parseRunArgs({"c", "m", "s", "o"});
  EXPECT_FALSE(a.realtime || a.deterministic || a.no_mapping || a.gt_poses || a.quiet);
  EXPECT_FALSE(a.association.has_value());
  EXPECT_EQ(a.device, "cpu");
  EXPECT_EQ(a.max_frames, -1);
  EXPECT_EQ(a.keyframe_every, 10);
  EXPECT_EQ(a.iterations_per_keyframe, -1);
}

TEST(RunArgs, RejectsBadInputNamingTheProblem) {
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--bogus"}); }).find("--bogus"), std::string::npos);
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s"}); }).find("OUTPUT_DIR"), std::string::npos);
  // --set takes one value: a fifth path is not swallowed into it.
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--set", "a.b=1", "extra"}); }).find("extra"),
            std::string::npos);
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--viewer-screenshot", "3"}); }).find("--viewer-screenshot"),
            std::string::npos);
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--keyframe-every", "4294967297"}); })
                .find("4294967297"),
            std::string::npos);  // out of range for an int, not wrapped to 1
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--association"}); }).find("--association"),
            std::string::npos);
  const std::string dev = inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--device", "tpu"}); });
  EXPECT_NE(dev.find("device"), std::string::npos);
  EXPECT_NE(dev.find("tpu"), std::string::npos);
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--max-frames", "12x"}); }).find("12x"),
            std::string::npos);
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--max-frames", "0"}); }).find("max_frames"),
            std::string::npos);
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--gt-poses", "--no-mapping"}); }).find("gt_poses"),
            std::string::npos);
  const std::string poses = inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--poses", "traj.txt"}); });
  EXPECT_NE(poses.find("poses = traj.txt"), std::string::npos) << poses;
  EXPECT_NE(poses.find("--gt-poses"), std::string::npos) << poses;
  EXPECT_EQ(parseRunArgs({"c", "m", "s", "o", "--gt-poses", "--poses", "traj.txt"}).poses_file, "traj.txt");
  // A replay takes an existing record and maps its keyframes: not with another mode's poses or without a mapper.
  const std::string missing_log = inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--replay-keyframes", "/nonexistent/k.log"}); });
  EXPECT_NE(missing_log.find("--replay-keyframes"), std::string::npos) << missing_log;
  const std::string self = "/proc/self/exe";  // a file that exists
  const std::string both = inputErrorOf([&] { parseRunArgs({"c", "m", "s", "o", "--gt-poses", "--replay-keyframes", self}); });
  EXPECT_NE(both.find("replay_keyframes = " + self), std::string::npos) << both;
  EXPECT_EQ(parseRunArgs({"c", "m", "s", "o", "--replay-keyframes", self}).replay_keyframes, self);
  EXPECT_NE(inputErrorOf([] { parseRunArgs({"c", "m", "s", "o", "--record-keyframes", "--no-mapping"}); })
                .find("record_keyframes"),
            std::string::npos);
  EXPECT_TRUE(parseRunArgs({"c", "m", "s", "o", "--record-keyframes"}).record_keyframes);
  bool help = false;
  parseRunArgs({"--help"}, &help);
  EXPECT_TRUE(help);
  // The usage is generated from the options: every flag the parser takes is in it.
  const std::string usage = runUsage("tum_rgbd");
  for (const char* flag : {"--association", "--realtime", "--deterministic", "--no-mapping", "--gt-poses",
                           "--poses", "--replay-keyframes", "--record-keyframes", "--no-frame-pipeline", "--device",
                           "--max-frames", "--keyframe-every", "--gt-seeding", "--seed-stride",
                           "--iterations-per-keyframe", "--set", "--help-mapper", "--closing-keyframe-gap", "--profile",
                           "--overwrite", "--quiet", "--viewer", "--viewer-size", "--viewer-camera",
                           "--viewer-no-overlays", "--viewer-close-on-finish", "--viewer-screenshot"})
    EXPECT_NE(usage.find(flag), std::string::npos) << flag;
  EXPECT_NE(usage.find("tum_rgbd"), std::string::npos);
  EXPECT_TRUE(parseRunArgs({"c", "m", "s", "o"}).frame_pipeline);
  EXPECT_FALSE(parseRunArgs({"c", "m", "s", "o", "--no-frame-pipeline"}).frame_pipeline);
  const RunArgs shot = parseRunArgs({"c", "m", "s", "o", "--viewer-screenshot", "12", "x.png", "--viewer-size", "800x600"});
  EXPECT_EQ(shot.viewer_screenshot_frame, 12);
  EXPECT_EQ(shot.viewer_screenshot_path, "x.png");
  EXPECT_EQ(shot.viewer_width, 800);
  EXPECT_EQ(shot.viewer_height, 600);
}

TEST(RunSummary, JsonHasEveryReportedField) {
  RunSummary s;
  s.frames = 120;
  s.keyframes = 12;
  s.gaussians = 34567;
  s.tracking_fps = 25.5;
  s.mapping_iterations = 900;
  s.wall_seconds = 7.25;
  s.peak_memory_bytes = 3u << 20;
  s.ate_rmse_m = 0.0123;
  s.poses_file = "/data/slam_run/CameraTrajectory_TUM.txt";
  const std::string j = s.toJson();
  for (const char* key : {"\"frames\": 120", "\"keyframes\": 12", "\"gaussians\": 34567", "\"tracking_fps\": 25.5",
                          "\"mapping_iterations\": 900", "\"wall_time_s\": 7.25", "\"peak_memory_mb\": 3",
                          "\"ate_rmse_m\": 0.0123", "\"poses_file\": \"/data/slam_run/CameraTrajectory_TUM.txt\""})
    EXPECT_NE(j.find(key), std::string::npos) << key << " missing in\n" << j;
  EXPECT_NE(inputErrorOf([&] { s.write("/nonexistent-dir/summary.json"); }).find("/nonexistent-dir"), std::string::npos);
}

TEST(PeakMemory, HighWaterMarkCoversATouchedAllocation) {
  const uint64_t before = peakResidentBytes();
  ASSERT_GT(before, 0u) << "/proc/self/status has no VmHWM";
  const size_t bytes = 64u << 20;
  std::vector<char> block(bytes);
  std::memset(block.data(), 1, bytes);  // touch every page so it becomes resident
  const uint64_t rss = currentResidentBytes();
  const uint64_t after = peakResidentBytes();
  EXPECT_GE(rss, bytes);
  EXPECT_GE(after, rss);
  EXPECT_GE(after, before);
  volatile char sink = block[bytes / 2];
  (void)sink;
}

TEST(RealtimePacer, SleepsUntilEachFrameIsDueAndCountsLateFrames) {
  using Clock = RealtimePacer::Clock;
  std::vector<Clock::time_point> sleeps;
  RealtimePacer pacer([&](Clock::time_point t) { sleeps.push_back(t); });
  const Clock::time_point t0 = Clock::now();
  auto ms = [](double v) { return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double, std::milli>(v)); };
  // Frame timestamps 100.000, 100.033, 100.066 s; the processing of frame 1 took 10 ms.
  EXPECT_EQ(pacer.waitFor(100.000, t0), t0);
  EXPECT_TRUE(sleeps.empty());
  const auto due1 = pacer.waitFor(100.033, t0 + ms(10));
  const double due1_ms = std::chrono::duration<double, std::milli>(due1 - t0).count();
  EXPECT_NEAR(due1_ms, 33.0, 1e-3);
  ASSERT_EQ(sleeps.size(), 1u);
  EXPECT_EQ(sleeps[0], due1);
  // Frame 2 arrives 50 ms late: no sleep, counted as late.
  pacer.waitFor(100.066, t0 + ms(116));
  EXPECT_EQ(sleeps.size(), 1u);
  EXPECT_EQ(pacer.lateFrames(), 1);
}

TEST(StopSignal, SigintSetsTheFlagInsteadOfKilling) {
  clearStopRequest();
  installStopSignalHandlers();
  EXPECT_FALSE(stopRequested());
  std::raise(SIGINT);
  EXPECT_TRUE(stopRequested());
  clearStopRequest();
  installStopSignalHandlers();  // the handler re-armed the default action; restore ours
  requestStop();
  EXPECT_TRUE(stopRequested());
  clearStopRequest();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
}

namespace {

PinholeIntrinsics testIntrinsics(int w = 64, int h = 48) {
  PinholeIntrinsics k = geogs::test::pinhole(w, h, 50, 52, 31.5, 23.25);
  return k;
}

Eigen::Isometry3d testPose() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1, -0.4).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.5, -0.2, 1.3);
  return T;
}

}  // namespace

TEST(GtKeyframeFeeder, EveryKthFrameAndSeedsReprojectToTheirPixelAndDepth) {
  const PinholeIntrinsics k = testIntrinsics();
  ImageRGB8 rgb(k.width, k.height, 3);
  ImageF depth(k.width, k.height, 1);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> ud(0.5f, 4.0f);
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      depth.at(u, v) = ud(rng);
      for (int c = 0; c < 3; ++c) rgb.at(u, v, c) = static_cast<uint8_t>((u * 3 + v * 5 + c * 70) % 256);
    }
  depth.at(4, 4) = 0.0f;                              // invalid: must not seed
  depth.at(12, 4) = std::numeric_limits<float>::quiet_NaN();  // invalid
  GtFeederOptions o;
  o.seeding = GtSeeding::kGrid;
  o.keyframe_every = 3;
  o.seed_stride = 8;
  o.voxel_size_m = 0;  // no de-duplication: every valid grid pixel seeds
  GtKeyframeFeeder feeder(o);
  const Eigen::Isometry3d T_world_cam = testPose();
  std::vector<uint64_t> ids;
  for (int f = 0; f < 7; ++f) {
    auto kf = feeder.offer(f, 10.0 + f / 30.0, T_world_cam, k, rgb, depth);
    ASSERT_EQ(kf.has_value(), f % 3 == 0) << "frame " << f;
    if (!kf) continue;
    ids.push_back(kf->id);
    EXPECT_DOUBLE_EQ(kf->timestamp, 10.0 + f / 30.0);
    EXPECT_TRUE((kf->T_cam_world * T_world_cam).matrix().isIdentity(1e-12));
    // 8 x 6 grid cells, two invalid pixels.
    EXPECT_EQ(kf->new_points.size(), 8u * 6u - 2u);
    for (const MapPointSeed& s : kf->new_points) {
      const Eigen::Vector3d p = kf->T_cam_world * s.point_in_world;
      const double u = k.fx * p.x() / p.z() + k.cx, v = k.fy * p.y() / p.z() + k.cy;
      const int ui = static_cast<int>(std::lround(u)), vi = static_cast<int>(std::lround(v));
      EXPECT_NEAR(u, ui, 1e-9);
      EXPECT_NEAR(v, vi, 1e-9);
      EXPECT_EQ((ui - 4) % 8, 0);
      EXPECT_EQ((vi - 4) % 8, 0);
      EXPECT_NEAR(p.z(), depth.at(ui, vi), 1e-6);
      EXPECT_NEAR(s.depth_in_keyframe, depth.at(ui, vi), 1e-6);
      EXPECT_NEAR(s.color.x() * 255.0f, rgb.at(ui, vi, 0), 1e-3);
      EXPECT_NEAR(s.color.z() * 255.0f, rgb.at(ui, vi, 2), 1e-3);
    }
  }
  EXPECT_EQ(ids, (std::vector<uint64_t>{0, 1, 2}));
  // seed_stride 0: keyframes without points (the mapper seeds from its own depth grid).
  o.seed_stride = 0;
  GtKeyframeFeeder bare(o);
  auto kf0 = bare.offer(0, 0, T_world_cam, k, rgb, depth);
  ASSERT_TRUE(kf0);
  EXPECT_TRUE(kf0->new_points.empty());
  EXPECT_EQ(kf0->depth.width(), k.width);
}

TEST(GtKeyframeFeeder, VoxelSetKeepsRepeatedSurfaceOut) {
  const PinholeIntrinsics k = testIntrinsics();
  ImageRGB8 rgb(k.width, k.height, 3, 128);
  ImageF depth(k.width, k.height, 1, 2.1f);  // fronto-parallel plane at 2.1 m
  GtFeederOptions o;
  o.seeding = GtSeeding::kGrid;
  o.keyframe_every = 1;
  o.seed_stride = 1;     // 2.1 / 50 = 0.042 m between neighbouring seeds...
  o.voxel_size_m = 0.2;  // ...so several seeds share a voxel: one seed per voxel survives
  GtKeyframeFeeder feeder(o);
  auto first = feeder.offer(0, 0, Eigen::Isometry3d::Identity(), k, rgb, depth);
  auto again = feeder.offer(1, 1, Eigen::Isometry3d::Identity(), k, rgb, depth);
  ASSERT_TRUE(first && again);
  // Independent count of the distinct voxels the plane's pixels fall into.
  const double d = static_cast<double>(2.1f);
  std::set<std::pair<int, int>> voxels;
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u)
      voxels.insert({static_cast<int>(std::floor(d * (u - k.cx) / k.fx / 0.2)),
                     static_cast<int>(std::floor(d * (v - k.cy) / k.fy / 0.2))});
  EXPECT_EQ(first->new_points.size(), voxels.size());
  EXPECT_EQ(again->new_points.size(), 0u) << "the same surface seen again must not be seeded twice";
  // Moving the camera 1 m along +x reveals new surface on that side only.
  double max_x_first = -1e9;
  for (const auto& s : first->new_points) max_x_first = std::max(max_x_first, s.point_in_world.x());
  Eigen::Isometry3d moved = Eigen::Isometry3d::Identity();
  moved.translation() = Eigen::Vector3d(1.0, 0, 0);
  auto shifted = feeder.offer(2, 2, moved, k, rgb, depth);
  ASSERT_TRUE(shifted);
  EXPECT_GT(shifted->new_points.size(), 0u);
  EXPECT_LT(shifted->new_points.size(), first->new_points.size());
  const double first_voxel_end = (std::floor(max_x_first / 0.2) + 1) * 0.2;
  for (const auto& s : shifted->new_points) EXPECT_GE(s.point_in_world.x(), first_voxel_end - 1e-9);
}

TEST(GtKeyframeFeeder, RejectsMismatchedInputsAndBadOptions) {
  const PinholeIntrinsics k = testIntrinsics();
  GtFeederOptions grid;
  grid.seeding = GtSeeding::kGrid;
  GtKeyframeFeeder feeder(grid);
  ImageRGB8 rgb(k.width, k.height, 3);
  ImageF depth(k.width - 1, k.height, 1);
  EXPECT_NE(inputErrorOf([&] { feeder.offer(0, 0, Eigen::Isometry3d::Identity(), k, rgb, depth); }).find("depth size"),
            std::string::npos);
  ImageRGB8 small(10, 10, 3);
  EXPECT_NE(inputErrorOf([&] { feeder.offer(0, 0, Eigen::Isometry3d::Identity(), k, small, depth); }).find("rgb size"),
            std::string::npos);
  GtFeederOptions bad;
  bad.keyframe_every = 0;
  const std::string msg = inputErrorOf([&] { bad.Check(); });
  EXPECT_NE(msg.find("GtFeederOptions"), std::string::npos);
  EXPECT_NE(msg.find("keyframe_every = 0"), std::string::npos);
  bad = {};
  bad.seed_stride = -1;
  EXPECT_NE(inputErrorOf([&] { bad.Check(); }).find("seed_stride = -1"), std::string::npos);
  bad = {};
  bad.max_depth_m = 0.05;
  EXPECT_NE(inputErrorOf([&] { bad.Check(); }).find("max_depth_m"), std::string::npos);
}

TEST(GtKeyframeFeeder, OrbSeedingFollowsOrbSlam3sRgbdKeyframeRule) {
  // Keypoints from a stand-in detector at known pixels and depths: ORB-SLAM3 creates a point at every keypoint
  // nearer than ThDepth and at least the 100 closest; all keypoints travel in the message.
  const PinholeIntrinsics k = testIntrinsics();
  ImageRGB8 rgb(k.width, k.height, 3, 90);
  ImageF depth(k.width, k.height, 1, 0.0f);
  std::vector<Eigen::Vector2f> keys;
  std::vector<double> key_depth;
  for (int i = 0; i < 300; ++i) {
    const int u = 1 + (i * 7) % (k.width - 2), v = 1 + (i * 13) % (k.height - 2);
    if (depth.at(u, v) > 0) continue;  // one keypoint per pixel
    // 40 keypoints nearer than 2 m, the rest between 2.5 and 6 m; every 10th without depth (a Kinect hole).
    const float d = i % 10 == 9 ? 0.0f : (i < 40 ? 0.5f + 0.03f * i : 2.5f + 0.01f * i);
    depth.at(u, v) = d;
    keys.emplace_back(static_cast<float>(u) + 0.25f, static_cast<float>(v) - 0.25f);
    key_depth.push_back(d);
  }
  GtFeederOptions o;  // seeding orb by default
  o.keyframe_every = 1;
  o.th_depth_m = 2.0;
  o.voxel_size_m = 0;
  int calls = 0;
  GtKeyframeFeeder feeder(o, [&](const ImageRGB8& image) {
    ++calls;
    EXPECT_EQ(image.width(), k.width);
    return keys;
  });
  auto kf = feeder.offer(0, 0, Eigen::Isometry3d::Identity(), k, rgb, depth);
  ASSERT_TRUE(kf);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(kf->keypoints.size(), keys.size());
  // Independent count: with depth, sorted; all <= 2 m, then far ones until more than 100 points.
  std::vector<double> valid;
  for (double d : key_depth)
    if (d > 0) valid.push_back(d);
  std::sort(valid.begin(), valid.end());
  size_t expected = 0;
  for (double d : valid) {
    ++expected;
    if (d > o.th_depth_m && expected > 100) break;
  }
  EXPECT_EQ(expected, 101u);  // the scene was built so that the "at least 100" part decides
  EXPECT_EQ(kf->new_points.size(), expected);
  // The points are the closest keypoints, at their sub-pixel positions and depths.
  double farthest = 0;
  for (const MapPointSeed& p : kf->new_points) {
    const Eigen::Vector3d c = p.point_in_world;
    farthest = std::max(farthest, c.z());
    const double u = k.fx * c.x() / c.z() + k.cx, v = k.fy * c.y() / c.z() + k.cy;
    EXPECT_NEAR(u - std::floor(u), 0.25, 1e-4);
    EXPECT_NEAR(std::ceil(v) - v, 0.25, 1e-4);
  }
  EXPECT_NEAR(farthest, valid[expected - 1], 1e-6);
  // Nearer than ThDepth for all: then every valid keypoint is a point, not only 100.
  GtFeederOptions all = o;
  all.th_depth_m = 10.0;
  GtKeyframeFeeder every(all, [&](const ImageRGB8&) { return keys; });
  EXPECT_EQ(every.offer(0, 0, Eigen::Isometry3d::Identity(), k, rgb, depth)->new_points.size(), valid.size());
  // ORB seeding without a detector is an error naming the option.
  EXPECT_NE(inputErrorOf([&] { GtKeyframeFeeder none(o); }).find("seeding"), std::string::npos);
}

TEST(UndistortRgbd, MovesADistortedSampleToItsPinholeProjection) {
  PinholeIntrinsics k = testIntrinsics(160, 120);
  k.fx = 120;
  k.fy = 121;
  k.cx = 80;
  k.cy = 60;
  // Barrel distortion of a typical wide-angle webcam (k1 k2 p1 p2 k3), with some tangential part.
  k.dist = {-0.28, 0.07, 0.002, -0.001, 0.0};
  // A 3D point off the optical axis; the distorted camera sees it at the forward-distorted pixel.
  const Eigen::Vector3d p(0.4, -0.3, 1.0);
  const double x = p.x() / p.z(), y = p.y() / p.z(), r2 = x * x + y * y;
  const double radial = 1 + k.dist[0] * r2 + k.dist[1] * r2 * r2 + k.dist[4] * r2 * r2 * r2;
  const double xd = x * radial + 2 * k.dist[2] * x * y + k.dist[3] * (r2 + 2 * x * x);
  const double yd = y * radial + k.dist[2] * (r2 + 2 * y * y) + 2 * k.dist[3] * x * y;
  const int ud = static_cast<int>(std::lround(k.fx * xd + k.cx)), vd = static_cast<int>(std::lround(k.fy * yd + k.cy));
  ImageRGB8 rgb(k.width, k.height, 3, 0);
  ImageF depth(k.width, k.height, 1, 0.0f);
  depth.at(ud, vd) = 1.0f;
  const PinholeIntrinsics ku = undistortRgbd(k, rgb, depth);
  EXPECT_FALSE(ku.hasDistortion());
  double su = 0, sv = 0;
  int n = 0;
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u)
      if (depth.at(u, v) > 0) { su += u; sv += v; ++n; }
  ASSERT_GT(n, 0);
  const double u_pin = k.fx * x + k.cx, v_pin = k.fy * y + k.cy;
  EXPECT_GT(std::hypot(u_pin - ud, v_pin - vd), 3.0) << "test point should move noticeably";
  EXPECT_NEAR(su / n, u_pin, 1.0);
  EXPECT_NEAR(sv / n, v_pin, 1.0);
}

// resources.csv: what a long run's memory model and its "no thread or file-handle growth" check read.
TEST(ResourceLog, CountsThreadsOpenFilesAndMemoryOfThisProcess) {
  const int64_t files0 = currentOpenFileCount(), threads0 = currentThreadCount();
  ASSERT_GE(files0, 3);  // stdin, stdout, stderr at least
  ASSERT_GE(threads0, 1);
  FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  EXPECT_EQ(currentOpenFileCount(), files0 + 1);
  std::atomic<bool> go{false};
  std::thread t([&] {
    while (!go) std::this_thread::yield();
  });
  EXPECT_EQ(currentThreadCount(), threads0 + 1);
  std::vector<char> block(64 << 20, 1);  // 64 MB touched
  EXPECT_GT(currentResidentBytes(), static_cast<uint64_t>(60) << 20);
  ResourceLog log(std::chrono::milliseconds(60000));
  log.sample(1, 2, 3, true);
  log.sample(4, 5, 6);  // within the period: no row
  ASSERT_EQ(log.rows().size(), 1u);
  EXPECT_EQ(log.rows()[0].frame, 1);
  EXPECT_EQ(log.rows()[0].gaussians, 3);
  EXPECT_EQ(log.rows()[0].threads, threads0 + 1);
  EXPECT_EQ(log.rows()[0].open_files, files0 + 1);
  go = true;
  t.join();
  std::fclose(f);
  log.sample(7, 8, 9, true);
  EXPECT_EQ(log.rows().back().threads, threads0);
  EXPECT_EQ(log.rows().back().open_files, files0);
  const std::string path = (std::filesystem::temp_directory_path() / ("geogs_resources_" + std::to_string(::getpid()) + ".csv")).string();
  log.write(path);
  std::ifstream in(path);
  std::string header, row;
  std::getline(in, header);
  std::getline(in, row);
  EXPECT_EQ(header, "seconds,frame,keyframes,gaussians,rss_bytes,threads,open_files");
  EXPECT_EQ(row.substr(row.find(',') + 1, 6), "1,2,3,");
  std::filesystem::remove(path);
  EXPECT_GT(block[12345], 0);
}
