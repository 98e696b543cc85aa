#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/camera_file.h"
#include "core/trajectory_eval.h"
#include "core/trajectory_io.h"
#include "datasets/sequence.h"
#include "datasets/synthetic_dataset.h"
#include "test_helpers.h"
#include "tests/support/intrinsics.h"

namespace fs = std::filesystem;
using namespace geogs;
using geogs_test::freshDir;

namespace {

std::string fileBytes(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

SyntheticOptions smallOptions(const std::string& dir, DatasetFormat f) {
  SyntheticOptions o;
  o.out_dir = dir;
  o.format = f;
  o.frames = 6;
  o.width = 96;
  o.height = 72;
  o.seed = 4;
  return o;
}

// An empty room (no furniture, posters or balls) with a camera at its centre looking along +x.
struct EmptyRoom {
  RoomOptions ro;
  std::unique_ptr<SyntheticRoom> room;
  EmptyRoom() {
    ro.posters = 0;
    ro.spheres = 0;
    ro.boxes = 0;
    room = std::make_unique<SyntheticRoom>(ro, 1);
    room->clearAround({room->center()}, 100.0);  // removes tables and the shelf as well
  }
};

}  // namespace

TEST(SyntheticRender, EmptyRoomDepthMatchesClosedForm) {
  EmptyRoom e;
  ASSERT_TRUE(e.room->boxes().empty());
  const Eigen::Vector3d S = e.ro.size, c = 0.5 * S;
  const Eigen::Isometry3d T = lookAt(c, c + Eigen::Vector3d::UnitX());
  PinholeIntrinsics K;
  K.width = 80;
  K.height = 60;
  K.fx = K.fy = 30.0;  // wide (106 deg): floor, ceiling and side walls are all in view
  K.cx = 39.5;
  K.cy = 29.5;
  ImageRGB8 rgb;
  ImageF depth, cosi;
  renderView(*e.room, K, T, 1, &rgb, &depth, &cosi);
  // Camera frame: x right = world -y, y down = world -z, z forward = world +x. A pixel ray
  // (a, b, 1) reaches the far wall at z = S.x/2, the floor at z = (S.z/2) / b (b > 0), the ceiling
  // at (S.z/2) / -b and the side walls at (S.y/2) / |a|: the depth is the smallest.
  double max_err = 0;
  for (int y = 0; y < K.height; ++y)
    for (int x = 0; x < K.width; ++x) {
      const double a = (x - K.cx) / K.fx, b = (y - K.cy) / K.fy;
      double z = S.x() / 2;
      if (b > 0) z = std::min(z, (S.z() / 2) / b);
      if (b < 0) z = std::min(z, (S.z() / 2) / -b);
      if (a != 0) z = std::min(z, (S.y() / 2) / std::abs(a));
      max_err = std::max(max_err, std::abs(static_cast<double>(depth.at(x, y)) - z));
    }
  EXPECT_LT(max_err, 1e-5);
  // Frontal wall at the image centre: incidence cos = 1.
  EXPECT_NEAR(cosi.at(40, 30), 1.0, 0.02);
}

TEST(SyntheticRender, DeterministicPerSeedAndTextured) {
  const std::string d1 = freshDir("syn_det1"), d2 = freshDir("syn_det2"), d3 = freshDir("syn_det3");
  SyntheticOptions o = smallOptions(d1, DatasetFormat::kTum);
  o.frames = 2;
  generateSyntheticSequence(o);
  o.out_dir = d2;
  generateSyntheticSequence(o);
  o.out_dir = d3;
  o.seed = 5;
  generateSyntheticSequence(o);
  const std::string f = "/rgb/0.033333.png", g = "/depth/0.033333.png";
  EXPECT_EQ(fileBytes(d1 + f), fileBytes(d2 + f));
  EXPECT_EQ(fileBytes(d1 + g), fileBytes(d2 + g));
  EXPECT_NE(fileBytes(d1 + f), fileBytes(d3 + f));
  // Texture: a good share of pixels differs from its right neighbour by more than 8 grey levels
  // (ORB needs contrast), and the image is not saturated.
  const auto seq = openSequence("tum", d1);
  const Frame fr = seq->frame(0);
  int edges = 0, saturated = 0, n = 0;
  for (int y = 0; y < fr.rgb.height(); ++y)
    for (int x = 0; x + 1 < fr.rgb.width(); ++x, ++n) {
      if (std::abs(int(fr.rgb.at(x, y, 1)) - int(fr.rgb.at(x + 1, y, 1))) > 8) ++edges;
      if (fr.rgb.at(x, y, 0) == 255 && fr.rgb.at(x, y, 1) == 255) ++saturated;
    }
  EXPECT_GT(edges, n / 20);
  EXPECT_LT(saturated, n / 20);
}

TEST(SyntheticRender, SupersamplingKeepsPixelCentreDepthAndAveragesColour) {
  RoomOptions ro;
  SyntheticRoom room(ro, 3);
  const Eigen::Vector3d c = room.center();
  const Eigen::Isometry3d T = lookAt(c, c + Eigen::Vector3d(1, 0.5, -0.4));
  PinholeIntrinsics K = geogs::test::pinhole(64, 48, 52.5, 52.5, 31.5, 23.5);
  ImageRGB8 rgb1, rgb2, rgb3;
  ImageF d1, d2, d3, c1, c2, c3;
  renderView(room, K, T, 1, &rgb1, &d1, &c1);
  renderView(room, K, T, 2, &rgb2, &d2, &c2);
  renderView(room, K, T, 3, &rgb3, &d3, &c3);
  EXPECT_EQ(d1.vector(), d2.vector());  // depth is always the exact pixel-centre ray
  EXPECT_EQ(d1.vector(), d3.vector());
  // Colours: supersampling only filters, so the mean colour barely moves (< 3 levels).
  double m1 = 0, m3 = 0;
  for (size_t i = 0; i < rgb1.size(); ++i) {
    m1 += rgb1.vector()[i];
    m3 += rgb3.vector()[i];
  }
  EXPECT_NEAR(m1 / static_cast<double>(rgb1.size()), m3 / static_cast<double>(rgb3.size()), 3.0);
  EXPECT_NE(rgb1.vector(), rgb3.vector());
}

TEST(SyntheticDataset, TumRoundTripHasExactGroundTruthAndConsistentGeometry) {
  const std::string d = freshDir("syn_tum");
  SyntheticOptions o = smallOptions(d, DatasetFormat::kTum);
  o.frames = 12;
  const SyntheticResult r = generateSyntheticSequence(o);
  for (const char* f : {"rgb.txt", "depth.txt", "groundtruth.txt", "associations.txt", "camera.yaml"})
    EXPECT_TRUE(fs::exists(d + "/" + f)) << f;
  const auto seq = openSequence("tum", d);
  ASSERT_EQ(seq->size(), 12u);
  EXPECT_DOUBLE_EQ(seq->intrinsics().fx, 525.0 * 96 / 640);
  EXPECT_DOUBLE_EQ(seq->intrinsics().cx, 47.5);
  EXPECT_FALSE(seq->intrinsics().hasDistortion());
  // The associations file gives the same frames.
  SequenceOptions ao;
  ao.association_file = "associations.txt";
  EXPECT_EQ(openSequence("tum", d, ao)->size(), 12u);
  for (size_t i = 0; i < 12; ++i) {
    const FrameRecord& rec = seq->record(i);
    ASSERT_TRUE(rec.T_world_cam.has_value());
    EXPECT_LT((rec.T_world_cam->matrix() - r.T_world_cam[i].matrix()).cwiseAbs().maxCoeff(), 1e-8);
  }
  // Multi-view consistency: frame 0's depth, back-projected with the GT pose and re-projected into
  // frame 11, matches frame 11's depth (up to the 0.2 mm quantisation and pixel rounding at edges).
  const Frame a = seq->frame(0), b = seq->frame(11);
  const PinholeIntrinsics& K = seq->intrinsics();
  const Eigen::Isometry3d T_b_a = b.T_world_cam->inverse() * *a.T_world_cam;
  int good = 0, total = 0;
  for (int y = 0; y < K.height; ++y)
    for (int x = 0; x < K.width; ++x) {
      const double z = a.depth.at(x, y);
      ASSERT_GT(z, 0.0);  // no holes without noise
      const Eigen::Vector3d pb = T_b_a * Eigen::Vector3d((x - K.cx) / K.fx * z, (y - K.cy) / K.fy * z, z);
      const double u = K.fx * pb.x() / pb.z() + K.cx, v = K.fy * pb.y() / pb.z() + K.cy;
      const int ui = static_cast<int>(std::lround(u)), vi = static_cast<int>(std::lround(v));
      if (ui < 0 || vi < 0 || ui >= K.width || vi >= K.height) continue;
      ++total;
      if (std::abs(static_cast<double>(b.depth.at(ui, vi)) - pb.z()) < 0.01 * pb.z()) ++good;
    }
  ASSERT_GT(total, K.width * K.height / 2);
  EXPECT_GT(good, 0.9 * total);
}

TEST(SyntheticDataset, ReplicaAndSevenScenesLayoutsLoadBack) {
  for (DatasetFormat f : {DatasetFormat::kReplica, DatasetFormat::kSevenScenes}) {
    const std::string d = freshDir("syn_" + toString(f));
    const SyntheticResult r = generateSyntheticSequence(smallOptions(d, f));
    const auto seq = openSequence(f, d);
    ASSERT_EQ(seq->size(), 6u) << toString(f);
    EXPECT_DOUBLE_EQ(seq->depthFactor(), f == DatasetFormat::kReplica ? 6553.5 : 1000.0);
    EXPECT_EQ(seq->intrinsics().width, 96);
    EXPECT_DOUBLE_EQ(seq->intrinsics().fy, r.intrinsics.fy);
    const Frame fr = seq->frame(5);
    ASSERT_TRUE(fr.T_world_cam.has_value());
    EXPECT_LT((fr.T_world_cam->matrix() - r.T_world_cam[5].matrix()).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_NEAR(fr.timestamp, 5.0 / 30.0, 1e-12);
    // Depth quantisation of each format: 1/6553.5 m or 1 mm.
    RoomOptions ro;
    SyntheticRoom room(ro, 4);
    std::vector<Eigen::Vector3d> eyes;
    for (const auto& T : r.T_world_cam) eyes.push_back(T.translation());
    room.clearAround(eyes, 0.35);
    ImageRGB8 rgb;
    ImageF depth, cosi;
    renderView(room, seq->intrinsics(), r.T_world_cam[5], 1, &rgb, &depth, &cosi);
    const double q = 0.5 / seq->depthFactor() + 1e-6;
    for (size_t i = 0; i < depth.size(); i += 7) ASSERT_NEAR(fr.depth.vector()[i], depth.vector()[i], q);
    // An external camera file (a shared tracker config saying DepthMapFactor 5000) sets the
    // intrinsics, but the data's own camera.yaml keeps the depth scale of its files.
    const std::string ext = freshDir("syn_ext_cam_" + toString(f)) + "/cam.yaml";
    writeCameraYaml(ext, seq->intrinsics(), 5000.0);
    SequenceOptions so;
    so.camera_file = ext;
    EXPECT_DOUBLE_EQ(openSequence(f, d, so)->depthFactor(), seq->depthFactor());
  }
}

// A Kinect v1 as 7-Scenes ships it: colour from the colour camera (its own focal), depth from the depth camera
// (585 * W / 640, centre at depth_offset in the colour frame), and ground truth + camera file of the depth camera.
TEST(SyntheticDataset, UnregisteredDepthComesFromTheDepthCamera) {
  const std::string d = freshDir("syn_unregistered");
  SyntheticOptions o = smallOptions(d, DatasetFormat::kTum);  // PNG colour: compared exactly
  o.width = 160;
  o.height = 120;
  o.unregistered_depth = true;
  const SyntheticResult r = generateSyntheticSequence(o);
  const auto seq = openSequence(DatasetFormat::kTum, d);
  const PinholeIntrinsics K_colour = syntheticIntrinsics(o), K_depth = seq->intrinsics();
  EXPECT_DOUBLE_EQ(K_colour.fx, 525.0 * 160 / 640);
  EXPECT_DOUBLE_EQ(K_depth.fx, 585.0 * 160 / 640);
  EXPECT_DOUBLE_EQ(r.intrinsics.fx, K_depth.fx);
  RoomOptions ro;
  SyntheticRoom room(ro, o.seed);
  std::vector<Eigen::Vector3d> eyes;
  for (const auto& T : r.T_world_cam) eyes.push_back(T.translation());
  room.clearAround(eyes, o.clearance);
  const Frame fr = seq->frame(3);
  ASSERT_TRUE(fr.T_world_cam.has_value());
  const Eigen::Isometry3d T_world_depth = *fr.T_world_cam;
  EXPECT_LT((T_world_depth.matrix() - r.T_world_cam[3].matrix()).cwiseAbs().maxCoeff(), 1e-6);
  Eigen::Isometry3d T_world_colour = T_world_depth;
  T_world_colour.translation() -= T_world_depth.linear() * o.depth_offset;  // depth centre = colour * offset
  EXPECT_NEAR((T_world_colour * o.depth_offset - T_world_depth.translation()).norm(), 0.0, 1e-12);
  ImageRGB8 rgb_c, rgb_d;
  ImageF depth_c, depth_d, cosi;
  renderView(room, K_colour, T_world_colour, o.supersample, &rgb_c, &depth_c, &cosi);
  renderView(room, K_depth, T_world_depth, 1, &rgb_d, &depth_d, &cosi);
  EXPECT_EQ(fr.rgb.vector(), rgb_c.vector());  // the colour image is the colour camera's (a flipped offset fails)
  const double q = 0.5 / seq->depthFactor() + 1e-6;
  size_t differs_from_registered = 0;
  for (size_t i = 0; i < depth_d.size(); ++i) {
    ASSERT_NEAR(fr.depth.vector()[i], depth_d.vector()[i], q) << "pixel " << i;  // the depth camera's map
    differs_from_registered += std::abs(fr.depth.vector()[i] - depth_c.vector()[i]) > 0.01f;
  }
  EXPECT_GT(differs_from_registered, depth_d.size() / 10);  // not the colour camera's depth
  // Geometry: a depth pixel back-projected with the depth camera lands where the colour camera sees the same
  // surface at the same distance (unoccluded pixels; nearest-pixel lookup on smooth room surfaces).
  int checked = 0, agree = 0;
  for (int y = 2; y < K_depth.height - 2; y += 3)
    for (int x = 2; x < K_depth.width - 2; x += 3) {
      const double z = fr.depth.at(x, y);
      if (z <= 0) continue;
      const Eigen::Vector3d p_depth(z * (x - K_depth.cx) / K_depth.fx, z * (y - K_depth.cy) / K_depth.fy, z);
      const Eigen::Vector3d p_colour = T_world_colour.inverse() * (T_world_depth * p_depth);
      const int u = static_cast<int>(std::lround(K_colour.fx * p_colour.x() / p_colour.z() + K_colour.cx));
      const int v = static_cast<int>(std::lround(K_colour.fy * p_colour.y() / p_colour.z() + K_colour.cy));
      if (u < 0 || v < 0 || u >= K_colour.width || v >= K_colour.height) continue;
      ++checked;
      agree += std::abs(static_cast<double>(depth_c.at(u, v)) - p_colour.z()) < 0.03 * p_colour.z();
    }
  ASSERT_GT(checked, 500);
  EXPECT_GT(agree, 0.9 * checked);
  // Bad options name the field.
  SyntheticOptions bad = o;
  bad.depth_focal = -1;
  EXPECT_THROW(bad.Check(), InputError);
  bad = o;
  bad.depth_offset = Eigen::Vector3d(std::nan(""), 0, 0);
  EXPECT_THROW(bad.Check(), InputError);
}

TEST(SyntheticMotion, LoopClosesHandheldIsSmoothAndInsideTheRoom) {
  const Eigen::Vector3d S(6, 5, 2.8);
  MotionOptions mo;
  mo.kind = MotionKind::kLoop;
  const auto loop = generateMotion(mo, 400, S, 3);
  EXPECT_LT((loop.front().matrix() - loop.back().matrix()).cwiseAbs().maxCoeff(), 1e-9);
  // ... after travelling a long way.
  double far = 0;
  for (const auto& T : loop) far = std::max(far, (T.translation() - loop.front().translation()).norm());
  EXPECT_GT(far, 1.5);
  mo.kind = MotionKind::kHandheld;
  const auto hand = generateMotion(mo, 900, S, 3);
  for (const auto* traj : {&loop, &hand}) {
    for (size_t i = 0; i < traj->size(); ++i) {
      const Eigen::Isometry3d& T = (*traj)[i];
      EXPECT_LT((T.linear().transpose() * T.linear() - Eigen::Matrix3d::Identity()).norm(), 1e-9);
      EXPECT_GT(T.linear().determinant(), 0.0);
      for (int k = 0; k < 3; ++k) {
        EXPECT_GT(T.translation()[k], 0.3);
        EXPECT_LT(T.translation()[k], S[k] - 0.3);
      }
      if (i == 0) continue;
      const Eigen::Isometry3d D = (*traj)[i - 1].inverse() * T;
      // Per frame at 30 Hz: < 2.5 cm and < 2 degrees (hand-held speeds, ORB-trackable).
      EXPECT_LT(D.translation().norm(), 0.025);
      EXPECT_LT(Eigen::AngleAxisd(D.linear()).angle(), 2.0 * M_PI / 180);
    }
  }
}

TEST(SyntheticMotion, FollowsTumTrajectoryUpToATranslation) {
  const std::string file = std::string(GEOGS_SHARED_DATA) + "/trajectories/freiburg1_desk-groundtruth.txt";
  if (!fs::exists(file)) GTEST_SKIP() << "no shared data";
  MotionOptions mo;
  mo.kind = MotionKind::kFile;
  mo.trajectory_file = file;
  const Eigen::Vector3d S(6, 5, 2.8);
  const auto poses = generateMotion(mo, 90, S, 1);
  const Trajectory tum = readTumTrajectory(file);
  Eigen::Isometry3d T0;
  ASSERT_TRUE(interpolatePose(tum, tum.front().timestamp, 0.1, &T0));
  for (int i = 0; i < 90; i += 10) {
    Eigen::Isometry3d Ti;
    ASSERT_TRUE(interpolatePose(tum, tum.front().timestamp + i / 30.0, 0.1, &Ti));
    // Same rotation, same displacement from the first pose.
    EXPECT_LT((poses[static_cast<size_t>(i)].linear() - Ti.linear()).norm(), 1e-9);
    EXPECT_LT(((poses[static_cast<size_t>(i)].translation() - poses[0].translation()) - (Ti.translation() - T0.translation())).norm(), 1e-9);
  }
  EXPECT_INPUT_ERROR_MENTIONS(generateMotion(mo, 100000, S, 1), "duration");
  // fr1_desk spans 2.4 m x 1.3 m over its 23 s: it does not fit a 2 m room with 0.3 m clearance.
  EXPECT_INPUT_ERROR_MENTIONS(generateMotion(mo, 600, Eigen::Vector3d(2, 2, 2.8), 1), "extent");
}

TEST(SyntheticNoise, KinectModelStatisticsAndHoles) {
  EmptyRoom e;
  const Eigen::Vector3d c = e.room->center();
  // Frontal view of the far wall only: every exact depth is S.x / 2 = 3 m.
  PinholeIntrinsics K = geogs::test::pinhole(160, 120, 131.25, 131.25, 79.5, 59.5);
  ImageRGB8 rgb;
  ImageF depth, cosi;
  renderView(*e.room, K, lookAt(c, c + Eigen::Vector3d::UnitX()), 1, &rgb, &depth, &cosi);
  for (float z : depth.vector()) ASSERT_NEAR(z, 3.0f, 1e-5f);
  DepthNoiseOptions no;
  no.sigma = 0.002;
  ImageF noisy = depth;
  applyDepthNoise(no, cosi, 9, 0, &noisy);
  double sum = 0, sq = 0;
  for (size_t i = 0; i < noisy.size(); ++i) {
    const double dz = static_cast<double>(noisy.vector()[i]) - 3.0;
    sum += dz;
    sq += dz * dz;
  }
  const double n = static_cast<double>(noisy.size());
  const double stddev = std::sqrt(sq / n - (sum / n) * (sum / n));
  // sigma * z^2 = 0.018 m; 19200 samples: the estimate is within ~1 % (3 sigma ~ 1.5 %).
  EXPECT_NEAR(stddev, 0.002 * 9.0, 0.018 * 0.03);
  EXPECT_NEAR(sum / n, 0.0, 0.018 * 0.03);
  // Holes: blob dropouts only (frontal wall: no grazing angles, edges or range cuts).
  DepthNoiseOptions ho;
  ho.holes = true;
  ho.dropout_fraction = 0.05;
  ImageF holed = depth;
  applyDepthNoise(ho, cosi, 9, 0, &holed);
  size_t zeros = 0;
  for (float z : holed.vector()) zeros += z == 0.0f;
  EXPECT_NEAR(static_cast<double>(zeros) / n, 0.05, 0.015);
  // Out of range and grazing angles.
  ho.dropout_fraction = 0;
  ho.max_range = 2.5;
  holed = depth;
  applyDepthNoise(ho, cosi, 9, 0, &holed);
  for (float z : holed.vector()) ASSERT_EQ(z, 0.0f);
  // Determinism in (seed, frame); a different frame gives different noise.
  ImageF again = depth, other = depth;
  applyDepthNoise(no, cosi, 9, 0, &again);
  applyDepthNoise(no, cosi, 9, 1, &other);
  EXPECT_EQ(again.vector(), noisy.vector());
  EXPECT_NE(other.vector(), noisy.vector());
}

TEST(SyntheticDataset, RefusesNonEmptyOutputUnlessOverwriting) {
  const std::string d = freshDir("syn_overwrite");
  SyntheticOptions o = smallOptions(d, DatasetFormat::kReplica);
  generateSyntheticSequence(o);
  geogs_test::writeText(d + "/notes.txt", "user file");
  o.frames = 3;
  EXPECT_INPUT_ERROR_MENTIONS(generateSyntheticSequence(o), "not empty");
  o.overwrite = true;
  generateSyntheticSequence(o);
  // The longer sequence's frames are gone (the loader would otherwise read 6 frames) ...
  EXPECT_EQ(openSequence("replica", d)->size(), 3u);
  // ... and files that are not part of a dataset are kept.
  EXPECT_TRUE(fs::exists(d + "/notes.txt"));
}

TEST(SyntheticOptionsCheck, BadValuesNameTheField) {
  SyntheticOptions o = smallOptions(freshDir("syn_bad"), DatasetFormat::kTum);
  o.frames = 0;
  EXPECT_INPUT_ERROR_MENTIONS(generateSyntheticSequence(o), "frames = 0");
  o = smallOptions(freshDir("syn_bad"), DatasetFormat::kTum);
  o.noise.sigma = -1;
  EXPECT_INPUT_ERROR_MENTIONS(generateSyntheticSequence(o), "sigma");
  o = smallOptions(freshDir("syn_bad"), DatasetFormat::kTum);
  o.room.size.x() = 1.0;
  EXPECT_INPUT_ERROR_MENTIONS(generateSyntheticSequence(o), "size[0]");
  o = smallOptions("", DatasetFormat::kTum);
  EXPECT_INPUT_ERROR_MENTIONS(generateSyntheticSequence(o), "out_dir");
  o = smallOptions(freshDir("syn_bad"), DatasetFormat::kTum);
  o.motion.kind = MotionKind::kFile;
  o.motion.trajectory_file = "/nonexistent/gt.txt";
  EXPECT_INPUT_ERROR_MENTIONS(generateSyntheticSequence(o), "/nonexistent/gt.txt");
}
