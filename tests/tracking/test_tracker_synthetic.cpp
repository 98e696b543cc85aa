// End-to-end tracking on rendered sequences with exact ground truth: ATE bound, determinism, loop
// detection on a revisit (and none without one), keyframe overlap, listener contract, input validation.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <future>
#include <map>
#include <mutex>

#include "core/error.h"
#include "core/trajectory_eval.h"
#include "orb_slam3/tracker.h"
#include "synthetic_room.h"

namespace geogs::orb {
namespace {

struct Sequence {
  std::vector<ImageRGB8> rgb;
  std::vector<ImageF> depth;
  std::vector<Eigen::Isometry3d> T_world_cam;
  std::vector<double> t;
};

constexpr double kArcReadout = 0.030;  ///< seconds, first to last row, of the "arc_rs" sequence

const Sequence& sequence(const std::string& name) {
  static std::map<std::string, Sequence> cache;
  auto it = cache.find(name);
  if (it != cache.end()) return it->second;
  std::vector<Eigen::Isometry3d> path;
  if (name == "arc") path = test::circlePath(240, 1.0, 0.5), path.resize(70);        // 105 deg
  else if (name == "loop") path = test::circlePath(150, 1.0, 0.5), path.resize(170);  // wraps past the start
  if (name == "loop")
    for (int i = 150; i < 170; ++i) path[i] = test::circlePath(150, 1.0, 0.5)[i - 150];
  // "arc_rs": the arc seen by a rolling-shutter RGB-D camera (30 ms readout, colour and depth), each row
  // rendered from the exact pose along the path at its capture time; the ground truth is the middle row's.
  const bool rs = name == "arc_rs";
  if (rs) path = test::circlePath(240, 1.0, 0.5), path.resize(70);
  const PinholeIntrinsics K = test::testIntrinsics();
  Sequence s;
  for (size_t i = 0; i < path.size(); ++i) {
    ImageRGB8 rgb;
    ImageF depth;
    std::vector<Eigen::Isometry3d> rows;
    for (int y = 0; rs && y < K.height; ++y)
      rows.push_back(test::circlePose(static_cast<double>(i) + rowTimeOffset(y, K.height, kArcReadout) * 30.0, 240,
                                      1.0, 0.5));
    test::renderRoom(test::Room{}, K, path[i], &rgb, &depth, rs ? &rows : nullptr);
    s.rgb.push_back(std::move(rgb));
    s.depth.push_back(std::move(depth));
    s.T_world_cam.push_back(path[i]);
    s.t.push_back(static_cast<double>(i) / 30.0);
  }
  return cache[name] = std::move(s);
}

CameraFileOptions settings() { return loadCameraFile(std::string(GEOGS_SOURCE_DIR) + "/cfg/orb_slam3/synthetic.yaml"); }

double ate(const Sequence& s, const std::vector<std::pair<double, Eigen::Isometry3d>>& est_poses) {
  Trajectory gt, est;
  for (size_t i = 0; i < s.t.size(); ++i) gt.push_back({s.t[i], s.T_world_cam[i]});
  for (auto& [t, T] : est_poses) est.push_back({t, T});
  return evaluateTrajectory(gt, est).ate.rmse;
}

struct RunResult {
  std::vector<std::pair<double, Eigen::Isometry3d>> traj;
  std::vector<std::pair<double, Eigen::Isometry3d>> kf_traj;
  TrackerStats stats;
  size_t lost = 0;
  size_t keyframes = 0;
};

/// pipelined: each frame's ORB features are extracted on another thread while the previous frame is tracked
/// (Tracker::extractFeatures, then track() with them), as the drivers' frame pipeline does.
RunResult run(const Sequence& s, TrackerOptions opt, size_t frames = SIZE_MAX, KeyframeListener* listener = nullptr,
              double readout = 0.0, bool pipelined = false) {
  CameraFileOptions cam = settings();
  cam.rolling_shutter_readout = readout;
  Tracker tracker(cam, opt, listener);
  RunResult r;
  const size_t n = std::min(frames, s.rgb.size());
  std::future<ExtractedFeatures> next;
  if (pipelined && n > 0) next = std::async(std::launch::async, [&] { return tracker.extractFeatures(s.rgb[0]); });
  for (size_t i = 0; i < n; ++i) {
    TrackResult res;
    if (pipelined) {
      ExtractedFeatures features = next.get();
      if (i + 1 < n) next = std::async(std::launch::async, [&, i] { return tracker.extractFeatures(s.rgb[i + 1]); });
      res = tracker.track(s.rgb[i], s.depth[i], s.t[i], std::move(features));
    } else {
      res = tracker.track(s.rgb[i], s.depth[i], s.t[i]);
    }
    if (getenv("TRK_DEBUG")) {
      const Eigen::Isometry3d d = (s.T_world_cam[0].inverse() * s.T_world_cam[i]).inverse() * res.T_cam_world.inverse();
      std::printf("frame %zu inliers %d kf %d err %.4f m %.3f deg\n", i, res.inliers, res.new_keyframe, d.translation().norm(),
                  Eigen::AngleAxisd(d.rotation()).angle() * 180 / M_PI);
    }
    r.lost += res.state != TrackingState::Ok;
  }
  tracker.shutdown();
  r.traj = tracker.cameraTrajectory();
  r.kf_traj = tracker.keyFrameTrajectory();
  r.stats = tracker.stats();
  r.keyframes = tracker.numKeyframes();
  return r;
}

TEST(TrackerSynthetic, ShortSequenceAteBelowHalfCentimetre) {
  const Sequence& s = sequence("arc");
  TrackerOptions opt;
  opt.deterministic = true;
  RunResult r = run(s, opt);
  EXPECT_EQ(r.lost, 0u);
  ASSERT_EQ(r.traj.size(), s.t.size());
  const double e = ate(s, r.traj);
  std::printf("arc: %zu frames, %zu keyframes, ATE %.4f m\n", s.t.size(), r.keyframes, e);
  EXPECT_LT(e, 0.005);
  if (getenv("TRK_DEBUG"))
    for (size_t i = 0; i < r.traj.size(); i += 5) {
      const Eigen::Isometry3d gt = s.T_world_cam[0].inverse() * s.T_world_cam[i];
      const Eigen::Isometry3d d = gt.inverse() * r.traj[i].second;
      std::printf("%3zu  dt=(%.4f %.4f %.4f) drot=%.3f deg  |gt t|=%.3f\n", i, d.translation().x(), d.translation().y(),
                  d.translation().z(), Eigen::AngleAxisd(d.rotation()).angle() * 180 / M_PI, gt.translation().norm());
    }
  // The first frame defines the world: identity pose.
  EXPECT_LT((r.traj.front().second.matrix() - Eigen::Matrix4d::Identity()).norm(), 1e-9);
}

// The arc again, on a rolling-shutter camera (0.79 rad/s yaw from the first frame on: rows 30 ms apart see the
// walls ~6 px apart). Tracked as global-shutter the trajectory is biased (3.3 mm against 1.2 mm for the
// global-shutter arc); with the readout in the camera file the keypoints are moved to the middle row's time
// (2.7 mm: the velocity of the motion model lags and is noisy). The tracker's own reprojection chi2 (GT-free)
// is lower with the right readout: what the readout self-calibration (scripts/calibrate_rolling_shutter.sh)
// relies on.
TEST(TrackerSynthetic, RollingShutterCompensationRemovesTheReadoutBias) {
  const Sequence& s = sequence("arc_rs");
  TrackerOptions opt;
  opt.deterministic = true;
  const RunResult gs = run(s, opt, SIZE_MAX, nullptr, 0.0);
  const RunResult rs = run(s, opt, SIZE_MAX, nullptr, kArcReadout);
  EXPECT_EQ(gs.lost, 0u);
  EXPECT_EQ(rs.lost, 1u);  // the first frame waits for the second, which gives the motion during it
  ASSERT_EQ(rs.traj.size(), s.t.size());  // ... and is then in the trajectory as the first keyframe
  const double e_gs = ate(s, gs.traj), e_rs = ate(s, rs.traj);
  const double chi_gs = gs.stats.track_chi2_sum / static_cast<double>(gs.stats.track_inliers);
  const double chi_rs = rs.stats.track_chi2_sum / static_cast<double>(rs.stats.track_inliers);
  std::printf("arc, rolling shutter 30 ms: ATE %.4f m as global shutter, %.4f m compensated; mean chi2 %.3f / %.3f\n",
              e_gs, e_rs, chi_gs, chi_rs);
  EXPECT_LT(e_rs, e_gs);
  EXPECT_LT(e_rs, 0.005);  // the global-shutter arc's bound
  EXPECT_LT(chi_rs, chi_gs);
}

// A rolling-shutter camera's first frame waits for the second; a sequence that ends before it still gets the
// frame's pose (the map is made from it at shutdown, as a global-shutter frame).
TEST(TrackerSynthetic, RollingShutterFirstFrameIsKeptWhenTheSequenceEnds) {
  const Sequence& s = sequence("arc_rs");
  TrackerOptions opt;
  opt.deterministic = true;
  const RunResult one = run(s, opt, 1, nullptr, kArcReadout);
  EXPECT_EQ(one.lost, 1u);  // reported "not initialised" when it came
  ASSERT_EQ(one.traj.size(), 1u);
  EXPECT_DOUBLE_EQ(one.traj[0].first, s.t[0]);
  EXPECT_LT((one.traj[0].second.matrix() - Eigen::Matrix4d::Identity()).norm(), 1e-12);
  EXPECT_EQ(one.keyframes, 1u);
  const RunResult two = run(s, opt, 2, nullptr, kArcReadout);
  ASSERT_EQ(two.traj.size(), 2u);
  EXPECT_EQ(two.lost, 1u);
  EXPECT_DOUBLE_EQ(two.traj[1].first, s.t[1]);
}

TEST(TrackerSynthetic, DeterministicModeGivesIdenticalTrajectories) {
  const Sequence& s = sequence("arc");
  TrackerOptions opt;
  opt.deterministic = true;
  RunResult a = run(s, opt, 45), b = run(s, opt, 45);
  ASSERT_EQ(a.traj.size(), b.traj.size());
  for (size_t i = 0; i < a.traj.size(); ++i) {
    EXPECT_EQ(a.traj[i].first, b.traj[i].first);
    EXPECT_TRUE(a.traj[i].second.matrix() == b.traj[i].second.matrix()) << "frame " << i;
  }
  EXPECT_EQ(a.keyframes, b.keyframes);
}

TEST(TrackerSynthetic, FeaturesExtractedAheadOnAnotherThreadGiveTheSameTrajectory) {
  // The frame pipeline: extraction of frame i + 1 runs concurrently with track() of frame i. With a rolling
  // shutter the frame's keypoints are compensated with the motion of the frame before, inside track(), so the
  // extraction ahead must not change that either.
  const Sequence& s = sequence("arc_rs");
  TrackerOptions opt;
  opt.deterministic = true;
  const RunResult serial = run(s, opt, 45, nullptr, kArcReadout, false);
  const RunResult piped = run(s, opt, 45, nullptr, kArcReadout, true);
  ASSERT_EQ(serial.traj.size(), piped.traj.size());
  ASSERT_GT(serial.traj.size(), 40u);
  for (size_t i = 0; i < serial.traj.size(); ++i) {
    EXPECT_EQ(serial.traj[i].first, piped.traj[i].first);
    EXPECT_TRUE(serial.traj[i].second.matrix() == piped.traj[i].second.matrix()) << "frame " << i;
  }
  EXPECT_EQ(serial.keyframes, piped.keyframes);
  EXPECT_EQ(serial.stats.track_inliers, piped.stats.track_inliers);
  // Features of another image size are refused, naming what is wrong.
  Tracker tracker(settings(), opt, nullptr);
  ExtractedFeatures wrong = tracker.extractFeatures(s.rgb[0]);
  wrong.width += 1;
  try {
    (void)tracker.track(s.rgb[0], s.depth[0], s.t[0], std::move(wrong));
    ADD_FAILURE() << "expected an input error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("extracted features"), std::string::npos) << e.what();
  }
}

TEST(TrackerSynthetic, LoopIsDetectedOnRevisitOnly) {
  TrackerOptions opt;
  opt.deterministic = true;
  const Sequence& loop = sequence("loop");
  RunResult r = run(loop, opt);
  std::printf("loop: %zu keyframes, %zu loops (candidates %zu, consistent %zu, geometry rejected %zu), ATE %.4f m\n",
              r.keyframes, r.stats.loops_closed, r.stats.loop_candidates, r.stats.loop_consistent,
              r.stats.loop_rejected_geometry, ate(loop, r.traj));
  ASSERT_GE(r.stats.loops_closed, 1u);
  // The loop joins the end of the circle to its beginning: keyframes far apart in id.
  const auto [cur, old] = r.stats.loop_pairs.front();
  EXPECT_GE(cur, old + 10);
  EXPECT_EQ(r.lost, 0u);
  EXPECT_LT(ate(loop, r.traj), 0.01);
  // Deterministic mode: each loop correction is followed by a synchronous global BA that merges.
  EXPECT_EQ(r.stats.global_ba_runs, r.stats.loops_closed);
  EXPECT_EQ(r.stats.global_ba_aborted, 0u);
  {
    TrackerOptions no_gba = opt;
    no_gba.global_ba_after_loop = false;
    RunResult g = run(loop, no_gba);
    std::printf("loop without global BA: ATE %.4f m (with: %.4f m)\n", ate(loop, g.traj), ate(loop, r.traj));
    EXPECT_EQ(g.stats.global_ba_runs, 0u);
    EXPECT_LT(ate(loop, r.traj), ate(loop, g.traj));  // the global BA reduces the error left by the pose graph
  }

  // The same circle stopped at 264 degrees: as many keyframes, no revisit, so no loop.
  RunResult n = run(loop, opt, 110);
  std::printf("no revisit: %zu keyframes, %zu loops (candidates %zu)\n", n.keyframes, n.stats.loops_closed,
              n.stats.loop_candidates);
  EXPECT_GE(n.keyframes, 10u);  // enough keyframes for loop detection to be active
  EXPECT_EQ(n.stats.loops_closed, 0u);
}

// Fraction of a pixel grid of view a whose surface point (exact, ray-cast) lies inside view b's image.
// The room is a convex box seen from inside, so nothing is occluded: this is the exact view overlap.
double viewOverlap(const Eigen::Isometry3d& T_world_a, const Eigen::Isometry3d& T_world_b) {
  const PinholeIntrinsics K = test::testIntrinsics();
  const Eigen::Isometry3d T_b_world = T_world_b.inverse();
  int n = 0, in = 0;
  for (int y = 10; y < K.height; y += 20)
    for (int x = 10; x < K.width; x += 20) {
      const Eigen::Vector3d d = T_world_a.rotation() * Eigen::Vector3d((x - K.cx) / K.fx, (y - K.cy) / K.fy, 1.0);
      double g;
      const double t = test::castRay(test::Room{}, T_world_a.translation(), d, &g);
      const Eigen::Vector3d Pb = T_b_world * (T_world_a.translation() + t * d);
      ++n;
      if (Pb.z() <= 0) continue;
      const double u = K.fx * Pb.x() / Pb.z() + K.cx, v = K.fy * Pb.y() / Pb.z() + K.cy;
      in += u >= 0 && u < K.width && v >= 0 && v < K.height;
    }
  return static_cast<double>(in) / n;
}

// The keyframe rule keeps consecutive keyframes overlapping (TrackerOptions::keyframe_min_overlap):
// measured on the exact view overlap of the ground-truth poses, against ORB-SLAM3's rule alone.
TEST(TrackerSynthetic, KeyframesKeepViewOverlapWithTheirPredecessor) {
  const Sequence& s = sequence("loop");
  auto minOverlap = [&](const RunResult& r, size_t* n_kfs) {
    double worst = 1.0;
    std::vector<size_t> frames;
    for (auto& [t, T] : r.kf_traj) frames.push_back(static_cast<size_t>(std::lround(t * 30.0)));
    std::sort(frames.begin(), frames.end());
    for (size_t k = 1; k < frames.size(); ++k)
      worst = std::min(worst, viewOverlap(s.T_world_cam[frames[k - 1]], s.T_world_cam[frames[k]]));
    *n_kfs = frames.size();
    return worst;
  };
  TrackerOptions opt;
  opt.deterministic = true;
  opt.loop_closing = false;
  const RunResult with_rule = run(s, opt, 150);
  opt.keyframe_min_overlap = 0.0;
  const RunResult orb_only = run(s, opt, 150);
  size_t n_with = 0, n_orb = 0;
  const double o_with = minOverlap(with_rule, &n_with), o_orb = minOverlap(orb_only, &n_orb);
  std::printf("keyframes %zu (min overlap %.3f) vs ORB-SLAM rule only %zu (%.3f); ATE %.4f vs %.4f m\n", n_with, o_with, n_orb, o_orb, ate(s, with_rule.traj), ate(s, orb_only.traj));
  EXPECT_EQ(with_rule.lost, 0u);
  // Measured: 21 keyframes, min overlap 0.48, ATE 3.1 mm; ORB-SLAM's rule alone: 14, 0.22, 11.4 mm.
  EXPECT_GE(o_with, 0.3);
  EXPECT_GT(o_with, o_orb);
  EXPECT_GT(n_with, n_orb);
  EXPECT_LT(ate(s, with_rule.traj), ate(s, orb_only.traj));  // the sparse keyframes carried the drift
}

TEST(TrackerSynthetic, RelocalisesAfterLoss) {
  const Sequence& s = sequence("arc");
  TrackerOptions opt;
  opt.deterministic = true;
  opt.vocabulary_train_keyframes = 4;  // the arc has ~7 keyframes
  opt.reset_if_lost_below_keyframes = 2;
  Tracker tracker(settings(), opt, nullptr);
  double t = 0;
  for (size_t i = 0; i < 60; ++i, t += 1.0 / 30) ASSERT_EQ(tracker.track(s.rgb[i], s.depth[i], t).state, TrackingState::Ok);
  ASSERT_GE(tracker.numKeyframes(), 4u);
  // A blank frame (no features) loses tracking; the map is kept.
  const ImageRGB8 blank(640, 480, 3, 128);
  const ImageF no_depth(640, 480, 1, 0.0f);
  EXPECT_EQ(tracker.track(blank, no_depth, t += 1.0 / 30).state, TrackingState::Lost);
  EXPECT_EQ(tracker.track(blank, no_depth, t += 1.0 / 30).state, TrackingState::Lost);
  // Back at an earlier viewpoint: relocalisation against the map.
  const size_t back = 20;
  const TrackResult r = tracker.track(s.rgb[back], s.depth[back], t += 1.0 / 30);
  ASSERT_EQ(r.state, TrackingState::Ok);
  EXPECT_EQ(tracker.stats().relocalisations, 1u);
  EXPECT_EQ(tracker.stats().map_resets, 0u);
  const Eigen::Isometry3d gt = s.T_world_cam[0].inverse() * s.T_world_cam[back];
  EXPECT_LT((r.T_cam_world.inverse().translation() - gt.translation()).norm(), 0.02);
  // Tracking continues from there.
  EXPECT_EQ(tracker.track(s.rgb[back + 1], s.depth[back + 1], t += 1.0 / 30).state, TrackingState::Ok);
}

// Records the order of what the tracker publishes: "k<id>" per keyframe, "R" per map reset.
class EventListener : public KeyframeListener {
 public:
  void onNewKeyframe(KeyframeMessage kf) override {
    std::lock_guard<std::mutex> l(m);
    events.push_back("k" + std::to_string(kf.id));
  }
  void onKeyframePosesChanged(KeyframePoseUpdate) override {}
  void onMapReset() override {
    std::lock_guard<std::mutex> l(m);
    events.push_back("R");
  }
  std::mutex m;
  std::vector<std::string> events;
};

TEST(TrackerSynthetic, EarlyLossResetsTheMap) {
  const Sequence& s = sequence("arc");
  TrackerOptions opt;
  opt.deterministic = true;
  EventListener listener;
  Tracker tracker(settings(), opt, &listener);
  double t = 0;
  for (size_t i = 0; i < 3; ++i, t += 1.0 / 30) tracker.track(s.rgb[i], s.depth[i], t);
  const ImageRGB8 blank(640, 480, 3, 128);
  const ImageF no_depth(640, 480, 1, 0.0f);
  tracker.track(blank, no_depth, t += 1.0 / 30);  // lost with <= 5 keyframes: reset
  EXPECT_EQ(tracker.stats().map_resets, 1u);
  EXPECT_EQ(tracker.numKeyframes(), 0u);
  EXPECT_EQ(tracker.track(s.rgb[10], s.depth[10], t += 1.0 / 30).state, TrackingState::Ok);  // re-initialised
  EXPECT_EQ(tracker.numKeyframes(), 1u);
  // The listener (the Gaussian mapper) hears of the reset once, after the old map's keyframes and before the
  // new map's first one.
  ASSERT_GE(listener.events.size(), 3u);
  EXPECT_EQ(std::count(listener.events.begin(), listener.events.end(), std::string("R")), 1);
  EXPECT_EQ(listener.events.front(), "k0");
  EXPECT_EQ(listener.events[listener.events.size() - 2], "R");
  EXPECT_NE(listener.events.back(), "R");
}

class RecordingListener : public KeyframeListener {
 public:
  void onNewKeyframe(KeyframeMessage kf) override {
    std::lock_guard<std::mutex> l(m);
    ids.push_back(kf.id);
    sizes_ok = sizes_ok && kf.rgb.width() == 640 && kf.depth.height() == 480 && kf.rgb.channels() == 3;
    points += kf.new_points.size();
    for (auto& p : kf.new_points) {
      // A seed lies at its recorded depth in front of its keyframe.
      const double z = (kf.T_cam_world * p.point_in_world).z();
      if (p.depth_in_keyframe > 0 && std::abs(z - p.depth_in_keyframe) > 0.05) ++bad_depth;
    }
  }
  void onKeyframePosesChanged(KeyframePoseUpdate u) override {
    std::lock_guard<std::mutex> l(m);
    updates += 1;
    for (auto& [id, T] : u.T_cam_world) known_update_ids += std::find(ids.begin(), ids.end(), id) != ids.end();
    updated_poses += u.T_cam_world.size();
  }
  std::mutex m;
  std::vector<uint64_t> ids;
  bool sizes_ok = true;
  size_t points = 0, bad_depth = 0, updates = 0, updated_poses = 0, known_update_ids = 0;
};

TEST(TrackerSynthetic, ThreadedRunPublishesKeyframesAndPoseChanges) {
  const Sequence& s = sequence("arc");
  RecordingListener listener;
  TrackerOptions opt;  // threads on
  RunResult r = run(s, opt, SIZE_MAX, &listener);
  EXPECT_EQ(r.lost, 0u);
  ASSERT_GE(listener.ids.size(), 3u);
  for (size_t i = 1; i < listener.ids.size(); ++i) EXPECT_GT(listener.ids[i], listener.ids[i - 1]);
  EXPECT_TRUE(listener.sizes_ok);
  EXPECT_GT(listener.points, 500u);
  EXPECT_LT(listener.bad_depth, listener.points / 50 + 1);  // BA moves few seeds by > 5 cm
  EXPECT_GT(listener.updates, 0u);
  EXPECT_EQ(listener.known_update_ids, listener.updated_poses);  // updates only name published keyframes
  EXPECT_LT(ate(s, r.traj), 0.01);
}

TEST(TrackerSynthetic, RejectsBadInput) {
  TrackerOptions opt;
  opt.deterministic = true;
  Tracker tracker(settings(), opt, nullptr);
  ImageRGB8 small(320, 240, 3);
  ImageF depth(320, 240, 1);
  EXPECT_THROW(tracker.track(small, depth, 0.0), InputError);
  const Sequence& s = sequence("arc");
  tracker.track(s.rgb[0], s.depth[0], 1.0);
  EXPECT_THROW(tracker.track(s.rgb[1], s.depth[1], 1.0), InputError);  // timestamp must increase
  TrackerOptions bad;
  bad.min_tracking_inliers = 2;
  EXPECT_THROW(Tracker(settings(), bad, nullptr), InputError);
  tracker.shutdown();
  tracker.shutdown();  // idempotent
}

}  // namespace
}  // namespace geogs::orb
