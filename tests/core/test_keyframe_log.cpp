// keyframes.log: what the recorder writes reads back bit for bit (the replay's promise of the recorded run's
// map rests on it), and a damaged record is an error naming the file and line.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "core/error.h"
#include "core/keyframe_log.h"

namespace fs = std::filesystem;
using namespace geogs;

namespace {

Eigen::Isometry3d pose(double a, double b, double c, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(b, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(c, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = t;
  return T;
}

/// A keyframe with values that have no short decimal form (thirds, square roots), so that a writer that
/// rounds anything is caught.
KeyframeMessage keyframe(uint64_t id, double timestamp, bool mask) {
  KeyframeMessage kf;
  kf.id = id;
  kf.timestamp = timestamp;
  kf.T_cam_world = pose(0.1 * id + 1.0 / 3, std::sqrt(2.0) / 7, -0.2, Eigen::Vector3d(1.0 / 3, -2.0 / 7, std::sqrt(3.0)));
  kf.intrinsics.fx = 585.0 / 3;
  kf.intrinsics.fy = 585.0 / 7;
  kf.intrinsics.cx = 319.5 + 1.0 / 9;
  kf.intrinsics.cy = 239.5;
  kf.intrinsics.width = 640;
  kf.intrinsics.height = 480;
  for (int i = 0; i < 3; ++i) {
    MapPointSeed s;
    s.id = 100 * id + i;
    s.point_in_world = Eigen::Vector3d(i / 3.0, std::sqrt(i + 2.0), -1.0 / (i + 7));
    s.color = Eigen::Vector3f(1.0f / 3, 2.0f / 7, 0.1f * i);
    s.depth_in_keyframe = i == 0 ? 0.0 : 1.0 / (i + 2);
    kf.new_points.push_back(s);
  }
  for (int i = 0; i < 5; ++i) kf.keypoints.emplace_back(10.0f / 3 * i, 480.0f - std::sqrt(static_cast<float>(i)));
  if (mask) kf.undistortion_mask = Image<uint8_t>(640, 480, 1);
  return kf;
}

class KeyframeLogTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("geogs_kflog_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  std::string write(const std::string& name, const std::string& text) const {
    std::ofstream(path(name)) << text;
    return path(name);
  }
  fs::path dir_;
};

}  // namespace

TEST_F(KeyframeLogTest, WhatIsRecordedReadsBackExactly) {
  KeyframeLogRecorder rec;
  rec.beginFrame(0, 0.0);
  rec.onNewKeyframe(keyframe(0, 0.0, false));
  rec.setFrameOutcome(true, pose(0, 0, 0, Eigen::Vector3d::Zero()));
  rec.beginFrame(1, 1.0 / 30);
  rec.setFrameOutcome(false, pose(0.3, 0, 0, Eigen::Vector3d(1, 2, 3)));
  rec.beginFrame(2, 2.0 / 30);
  // Keyframe 1 of frame 1 arrives during frame 2 (from local mapping), then a loop correction.
  rec.onNewKeyframe(keyframe(1, 1.0 / 30, true));
  KeyframePoseUpdate u;
  u.loop_closure = true;
  u.T_cam_world = {{0, pose(0.01, 0.02, 1.0 / 3, Eigen::Vector3d(1e-9, -1e12, 1.0 / 3))}, {1, pose(0, 0, 0, Eigen::Vector3d(0.5, 0, 0))}};
  rec.onKeyframePosesChanged(u);
  rec.setFrameOutcome(true, pose(0.2, 0.1, 0, Eigen::Vector3d(1.0 / 3, 0, 0)));
  rec.onMapReset();
  rec.beginFinish();
  rec.onNewKeyframe(keyframe(2, 2.0 / 30, false));  // a closing keyframe
  const Trajectory cam = {{0.0, pose(0, 0, 0, Eigen::Vector3d::Zero())}, {2.0 / 30, pose(0.1, 0.2, 0.3, Eigen::Vector3d(1.0 / 7, 2, 3))}};
  const Trajectory kfs = {{0.0, pose(0, 0, 0, Eigen::Vector3d::Zero())}};
  rec.write(path("keyframes.log"), cam, kfs);

  const KeyframeLog log = readKeyframeLog(path("keyframes.log"));
  ASSERT_EQ(log.frames.size(), 3u);
  EXPECT_EQ(log.frames[1].index, 1);
  EXPECT_EQ(log.frames[1].timestamp, 1.0 / 30);
  EXPECT_FALSE(log.frames[1].tracked);
  EXPECT_TRUE(log.frames[2].tracked);
  EXPECT_TRUE(log.frames[1].T_world_cam.matrix() == pose(0.3, 0, 0, Eigen::Vector3d(1, 2, 3)).matrix());
  ASSERT_EQ(log.events.size(), 5u);
  using Kind = KeyframeLogEvent::Kind;
  EXPECT_EQ(log.events[0].kind, Kind::kKeyframe);
  EXPECT_EQ(log.events[0].during_frame, 0);
  EXPECT_EQ(log.events[1].during_frame, 2);
  EXPECT_EQ(log.events[1].source_frame, 1);  // found by its timestamp
  EXPECT_TRUE(log.events[1].had_undistortion_mask);
  EXPECT_FALSE(log.events[0].had_undistortion_mask);
  EXPECT_EQ(log.events[2].kind, Kind::kPoseUpdate);
  EXPECT_EQ(log.events[3].kind, Kind::kMapReset);
  EXPECT_EQ(log.events[4].during_frame, -1);  // after "finish"
  EXPECT_EQ(log.events[4].source_frame, 2);
  for (int e : {0, 1, 4}) {
    const KeyframeMessage want = keyframe(e == 4 ? 2 : e, log.events[e].keyframe.timestamp, false);
    const KeyframeMessage& got = log.events[e].keyframe;
    EXPECT_EQ(got.id, want.id);
    EXPECT_TRUE(got.T_cam_world.matrix() == want.T_cam_world.matrix()) << e;
    EXPECT_EQ(got.intrinsics.fx, want.intrinsics.fx);
    EXPECT_EQ(got.intrinsics.fy, want.intrinsics.fy);
    EXPECT_EQ(got.intrinsics.cx, want.intrinsics.cx);
    EXPECT_EQ(got.intrinsics.width, 640);
    EXPECT_TRUE(got.rgb.empty());  // images are not recorded
    ASSERT_EQ(got.new_points.size(), want.new_points.size());
    for (size_t i = 0; i < want.new_points.size(); ++i) {
      EXPECT_EQ(got.new_points[i].id, want.new_points[i].id);
      EXPECT_TRUE(got.new_points[i].point_in_world == want.new_points[i].point_in_world);
      EXPECT_TRUE(got.new_points[i].color == want.new_points[i].color);
      EXPECT_EQ(got.new_points[i].depth_in_keyframe, want.new_points[i].depth_in_keyframe);
    }
    ASSERT_EQ(got.keypoints.size(), want.keypoints.size());
    for (size_t i = 0; i < want.keypoints.size(); ++i) EXPECT_TRUE(got.keypoints[i] == want.keypoints[i]) << i;
  }
  const KeyframePoseUpdate& gu = log.events[2].update;
  EXPECT_TRUE(gu.loop_closure);
  ASSERT_EQ(gu.T_cam_world.size(), 2u);
  EXPECT_EQ(gu.T_cam_world[0].first, 0u);
  EXPECT_TRUE(gu.T_cam_world[0].second.matrix() == u.T_cam_world[0].second.matrix());
  ASSERT_EQ(log.camera_trajectory.size(), 2u);
  EXPECT_EQ(log.camera_trajectory[1].timestamp, 2.0 / 30);
  EXPECT_TRUE(log.camera_trajectory[1].T_world_cam.matrix() == cam[1].T_world_cam.matrix());
  ASSERT_EQ(log.keyframe_trajectory.size(), 1u);
}

TEST_F(KeyframeLogTest, ADamagedRecordNamesTheFileAndLine) {
  auto message = [&](const std::string& name, const std::string& text) {
    try {
      readKeyframeLog(write(name, text));
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string id = " 1 0 0 0 0 1 0 0 0 0 1 0";  // an identity pose's 12 numbers
  const std::string kf = "keyframe 0 0 0" + id + " 500 500 320 240 640 480 0 1 1\n";
  const std::string good = "geogs_keyframe_log 1\nframe 0 0\n" + kf + "point 0 1 2 3 0.5 0.5 0.5 1\nkeypoints 10 20\nfinish\nend\n";
  EXPECT_EQ(message("good", good), "no error");
  const std::string truncated = message("truncated", good.substr(0, good.rfind("end")));
  EXPECT_NE(truncated.find(path("truncated")), std::string::npos) << truncated;
  EXPECT_NE(truncated.find("no 'end'"), std::string::npos) << truncated;
  const std::string version = message("version", "geogs_keyframe_log 2\nend\n");
  EXPECT_NE(version.find(path("version") + ":1"), std::string::npos) << version;
  EXPECT_NE(version.find("version 2"), std::string::npos) << version;
  EXPECT_NE(message("other", "# timestamp tx ty tz qx qy qz qw\n").find("not a keyframe log"), std::string::npos);
  // The keyframe announces one point and the next record is the keypoints line.
  const std::string missing_point = message("missing_point", "geogs_keyframe_log 1\nframe 0 0\n" + kf + "keypoints 10 20\nfinish\nend\n");
  EXPECT_NE(missing_point.find(path("missing_point") + ":4"), std::string::npos) << missing_point;
  EXPECT_NE(missing_point.find("expected 'point' 1 of 1"), std::string::npos) << missing_point;
  const std::string few_keypoints =
      message("few", "geogs_keyframe_log 1\nframe 0 0\n" + kf + "point 0 1 2 3 0.5 0.5 0.5 1\nkeypoints 10\nfinish\nend\n");
  EXPECT_NE(few_keypoints.find(path("few") + ":5"), std::string::npos) << few_keypoints;
  const std::string nan = message("nan", "geogs_keyframe_log 1\nframe 0 nan\nfinish\nend\n");
  EXPECT_NE(nan.find(path("nan") + ":2"), std::string::npos) << nan;
  const std::string not_rigid = message("scaled", "geogs_keyframe_log 1\nframe 0 0\noutcome 1 2 0 0 0 0 1 0 0 0 0 1 0\nfinish\nend\n");
  EXPECT_NE(not_rigid.find("not a rotation"), std::string::npos) << not_rigid;
  const std::string orphan = message("orphan", "geogs_keyframe_log 1\nframe 0 0\nkeyframe 0 -1 5" + id +
                                                   " 500 500 320 240 640 480 0 0 0\nkeypoints\nfinish\nend\n");
  EXPECT_NE(orphan.find("names no source frame"), std::string::npos) << orphan;
  const std::string wide = message("wide", "geogs_keyframe_log 1\nframe 0 0\nkeyframe 0 0 0" + id +
                                             " 500 500 320 240 3000000000 480 0 0 0\nkeypoints\nfinish\nend\n");
  EXPECT_NE(wide.find("'3000000000' must be an integer in [1, 65536]"), std::string::npos) << wide;
  const std::string unknown = message("unknown", "geogs_keyframe_log 1\nframes 0 0\nend\n");
  EXPECT_NE(unknown.find("unknown record 'frames'"), std::string::npos) << unknown;
  EXPECT_NE(message("order", "geogs_keyframe_log 1\nframe 3 0\nframe 2 0\nfinish\nend\n").find("does not follow"),
            std::string::npos);
  EXPECT_NE(message("missing", "").find("empty"), std::string::npos);
  EXPECT_THROW(readKeyframeLog(path("does_not_exist")), InputError);
}
