// KeyframeReplayer against what it must hand the mapper: each recorded message during the frame it arrived in, a
// keyframe's images from its own (possibly earlier) frame, and the substitutions moving points with their keyframe.
#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/keyframe_log.h"
#include "system/keyframe_replay.h"

using namespace geogs;
using geogs::system::KeyframeReplayer;
using geogs::system::ReplayOptions;

namespace {

struct Captured {
  std::vector<KeyframeMessage> keyframes;
  std::vector<KeyframePoseUpdate> updates;
  int resets = 0;
};

class CapturingListener : public KeyframeListener {
 public:
  explicit CapturingListener(Captured* c) : c_(c) {}
  void onNewKeyframe(KeyframeMessage kf) override { c_->keyframes.push_back(std::move(kf)); }
  void onKeyframePosesChanged(KeyframePoseUpdate u) override { c_->updates.push_back(std::move(u)); }
  void onMapReset() override { ++c_->resets; }

 private:
  Captured* c_;
};

PinholeIntrinsics camera() {
  PinholeIntrinsics k;
  k.fx = k.fy = 50;
  k.cx = 15.5;
  k.cy = 11.5;
  k.width = 32;
  k.height = 24;
  return k;
}

Eigen::Isometry3d pose(double angle, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(angle, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  T.translation() = t;
  return T;
}

/// Frame i: every pixel of colour (10 i, 0, 0), depth 1 + i, ground truth pose(0.1 i, (i, 0, 0)).
Frame makeFrame(size_t i) {
  Frame f;
  f.index = i;
  f.timestamp = i / 30.0;
  f.rgb = ImageRGB8(32, 24, 3, 0);
  for (int y = 0; y < 24; ++y)
    for (int x = 0; x < 32; ++x) f.rgb.at(x, y, 0) = static_cast<uint8_t>(10 * i);
  f.depth = ImageF(32, 24, 1, 1.0f + static_cast<float>(i));
  f.T_world_cam = pose(0.1 * static_cast<double>(i), Eigen::Vector3d(static_cast<double>(i), 0, 0));
  return f;
}

/// Four frames; keyframe 0 of frame 0 during frame 0, keyframe 1 of frame 1 during frame 3 (as from local mapping),
/// a pose update of keyframe 1 during frame 3, and keyframe 2 of frame 3 while the run shut down.
std::shared_ptr<KeyframeLog> makeLog() {
  auto log = std::make_shared<KeyframeLog>();
  for (int i = 0; i < 4; ++i) {
    KeyframeLogFrame f;
    f.index = i;
    f.timestamp = i / 30.0;
    f.tracked = i != 2;
    f.T_world_cam = pose(0.05 * i, Eigen::Vector3d(0, i, 0));
    log->frames.push_back(f);
  }
  auto keyframe = [](uint64_t id, int64_t source, int64_t during) {
    KeyframeLogEvent e;
    e.kind = KeyframeLogEvent::Kind::kKeyframe;
    e.during_frame = during;
    e.source_frame = source;
    e.keyframe.id = id;
    e.keyframe.timestamp = source / 30.0;
    e.keyframe.T_cam_world = pose(0.05 * source, Eigen::Vector3d(0, source, 0)).inverse();
    e.keyframe.intrinsics = camera();
    MapPointSeed p;
    p.id = id;
    p.point_in_world = Eigen::Vector3d(0.3, -0.2, 2.0 + source);
    e.keyframe.new_points.push_back(p);
    e.keyframe.keypoints = {Eigen::Vector2f(10, 12), Eigen::Vector2f(20, 5)};
    return e;
  };
  log->events.push_back(keyframe(0, 0, 0));
  log->events.push_back(keyframe(1, 1, 3));
  KeyframeLogEvent u;
  u.kind = KeyframeLogEvent::Kind::kPoseUpdate;
  u.during_frame = 3;
  u.update.T_cam_world = {{1, pose(0.2, Eigen::Vector3d(1, 1, 1))}};
  log->events.push_back(u);
  log->events.push_back(keyframe(2, 3, -1));
  log->camera_trajectory = {{0.0, Eigen::Isometry3d::Identity()}};
  log->keyframe_trajectory = {{0.0, Eigen::Isometry3d::Identity()}, {1 / 30.0, pose(0.3, Eigen::Vector3d(0, 0, 1))}};
  return log;
}

}  // namespace

TEST(KeyframeReplayer, HandsOverEachMessageDuringItsFrameWithItsOwnFramesImages) {
  std::vector<size_t> loaded;
  KeyframeReplayer r(makeLog(), "k.log", camera(), [&](size_t i) {
    loaded.push_back(i);
    return makeFrame(i);
  });
  Captured c;
  CapturingListener out(&c);
  EXPECT_TRUE(r.onFrame(makeFrame(0), out).tracked);
  ASSERT_EQ(c.keyframes.size(), 1u);
  EXPECT_EQ(c.keyframes[0].rgb.at(5, 5, 0), 0);
  EXPECT_TRUE(c.keyframes[0].undistortion_mask.empty());  // no distortion: no border
  r.onFrame(makeFrame(1), out);
  EXPECT_FALSE(r.onFrame(makeFrame(2), out).tracked);  // the recorded outcome
  EXPECT_EQ(c.keyframes.size(), 1u);
  r.onFrame(makeFrame(3), out);
  ASSERT_EQ(c.keyframes.size(), 2u);
  // Keyframe 1 was made from frame 1 and arrived during frame 3: frame 1's images, read again.
  EXPECT_EQ(loaded, std::vector<size_t>{1});
  EXPECT_EQ(c.keyframes[1].id, 1u);
  EXPECT_EQ(c.keyframes[1].rgb.at(5, 5, 0), 10);
  EXPECT_EQ(c.keyframes[1].depth.at(5, 5), 2.0f);
  EXPECT_EQ(c.keyframes[1].keypoints.size(), 2u);
  ASSERT_EQ(c.updates.size(), 1u);
  EXPECT_TRUE(c.updates[0].T_cam_world[0].second.isApprox(pose(0.2, Eigen::Vector3d(1, 1, 1))));
  // The shutdown's keyframe, from the last frame (loaded again: the replay keeps no frame).
  EXPECT_TRUE(r.onFinish(out));
  ASSERT_EQ(c.keyframes.size(), 3u);
  EXPECT_EQ(c.keyframes[2].rgb.at(0, 0, 0), 30);
  EXPECT_EQ(r.cameraTrajectory().size(), 1u);  // the record's
}

TEST(KeyframeReplayer, AReplayStoppedEarlyDropsTheShutdownsMessages) {
  KeyframeReplayer r(makeLog(), "k.log", camera(), [](size_t i) { return makeFrame(i); });
  Captured c;
  CapturingListener out(&c);
  r.onFrame(makeFrame(0), out);
  r.onFrame(makeFrame(1), out);
  EXPECT_FALSE(r.onFinish(out));
  EXPECT_EQ(c.keyframes.size(), 1u);
}

TEST(KeyframeReplayer, AnotherSequenceOrCameraIsRefusedNamingTheRecord) {
  KeyframeReplayer r(makeLog(), "k.log", camera(), [](size_t i) { return makeFrame(i); });
  Captured c;
  CapturingListener out(&c);
  Frame late = makeFrame(0);
  late.timestamp += 1.0;
  try {
    r.onFrame(late, out);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("k.log: frame 0 timestamp"), std::string::npos) << e.what();
  }
  PinholeIntrinsics other = camera();
  other.fx = 60;
  KeyframeReplayer r2(makeLog(), "k.log", other, [](size_t i) { return makeFrame(i); });
  try {
    r2.onFrame(makeFrame(0), out);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("k.log: keyframe 0 intrinsics"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("another camera file"), std::string::npos) << e.what();
  }
}

TEST(KeyframeReplayer, SubstitutedPosesKeepEachPointWhereItsKeyframeSawIt) {
  const std::shared_ptr<KeyframeLog> log = makeLog();
  for (int mode = 0; mode < 2; ++mode) {
    ReplayOptions o;
    o.poses = mode == 0 ? geogs::system::ReplayPoses::kGroundTruth : geogs::system::ReplayPoses::kFinal;
    KeyframeReplayer r(log, "k.log", camera(), [](size_t i) { return makeFrame(i); }, o);
    Captured c;
    CapturingListener out(&c);
    for (size_t i = 0; i < 4; ++i) r.onFrame(makeFrame(i), out);
    ASSERT_EQ(c.keyframes.size(), 2u);
    const KeyframeLogEvent& rec = log->events[1];  // keyframe 1
    const Eigen::Isometry3d want_T_world_cam =
        mode == 0 ? *makeFrame(1).T_world_cam : log->keyframe_trajectory[1].T_world_cam;
    EXPECT_TRUE(c.keyframes[1].T_cam_world.isApprox(want_T_world_cam.inverse(), 1e-12)) << mode;
    // The point in its keyframe's camera is the recorded one.
    const Eigen::Vector3d in_cam_recorded = rec.keyframe.T_cam_world * rec.keyframe.new_points[0].point_in_world;
    const Eigen::Vector3d in_cam_now = c.keyframes[1].T_cam_world * c.keyframes[1].new_points[0].point_in_world;
    EXPECT_LT((in_cam_now - in_cam_recorded).norm(), 1e-12) << mode;
    EXPECT_GT((c.keyframes[1].new_points[0].point_in_world - rec.keyframe.new_points[0].point_in_world).norm(), 0.1);
    // The pose update carries the substituted pose, not the recorded one.
    ASSERT_EQ(c.updates.size(), 1u);
    EXPECT_TRUE(c.updates[0].T_cam_world[0].second.isApprox(want_T_world_cam.inverse(), 1e-12)) << mode;
    if (mode == 0) {
      ASSERT_EQ(r.cameraTrajectory().size(), 4u);  // the ground truth at every frame replayed
      EXPECT_TRUE(r.cameraTrajectory()[2].T_world_cam.isApprox(*makeFrame(2).T_world_cam));
      ASSERT_EQ(r.keyframeTrajectory().size(), 2u);  // at the record's keyframe timestamps
    }
  }
}
