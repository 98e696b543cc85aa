#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "core/image_io.h"
#include "core/text_parse.h"
#include "datasets/sequence.h"
#include "test_helpers.h"

namespace fs = std::filesystem;
using namespace geogs;
using geogs_test::freshDir;
using geogs_test::writeText;

namespace {
const std::string kShared = GEOGS_SHARED_DATA;
const std::string k7Scenes = kShared + "/7scenes-redkitchen-0000-0399";
const std::string kTum2 = kShared + "/tum-fr2-desk-2frames";

// Back-projects frame a's depth with its GT pose and intrinsics, projects into frame b and returns
// the median relative difference to b's own depth (over pixels visible in both). Small only if
// depth scale, intrinsics and the T_world_cam convention are all right.
double medianReprojectionDepthError(const Sequence& seq, const Frame& a, const Frame& b, int step) {
  const PinholeIntrinsics& K = seq.intrinsics();
  const Eigen::Isometry3d T_b_a = b.T_world_cam->inverse() * *a.T_world_cam;
  std::vector<double> rel;
  for (int y = 0; y < K.height; y += step)
    for (int x = 0; x < K.width; x += step) {
      const double z = a.depth.at(x, y);
      if (z <= 0) continue;
      const Eigen::Vector3d p_a((x - K.cx) / K.fx * z, (y - K.cy) / K.fy * z, z);
      const Eigen::Vector3d p_b = T_b_a * p_a;
      if (p_b.z() <= 0.1) continue;
      const int u = static_cast<int>(std::lround(K.fx * p_b.x() / p_b.z() + K.cx));
      const int v = static_cast<int>(std::lround(K.fy * p_b.y() / p_b.z() + K.cy));
      if (u < 0 || v < 0 || u >= K.width || v >= K.height) continue;
      const double zb = b.depth.at(u, v);
      if (zb <= 0) continue;
      rel.push_back(std::abs(zb - p_b.z()) / p_b.z());
    }
  if (rel.size() < 100) return 1e9;
  std::nth_element(rel.begin(), rel.begin() + static_cast<long>(rel.size() / 2), rel.end());
  return rel[rel.size() / 2];
}
}  // namespace

TEST(SevenScenes, LoadsSharedRedkitchen) {
  if (!fs::exists(k7Scenes)) GTEST_SKIP() << "no shared data";
  const auto seq = openSequence("sevenscenes", k7Scenes);
  ASSERT_EQ(seq->size(), 400u);
  EXPECT_EQ(seq->format(), DatasetFormat::kSevenScenes);
  const PinholeIntrinsics& K = seq->intrinsics();
  EXPECT_EQ(K.width, 640);
  EXPECT_EQ(K.height, 480);
  EXPECT_DOUBLE_EQ(K.fx, 585.0);
  EXPECT_DOUBLE_EQ(K.cy, 240.0);
  EXPECT_DOUBLE_EQ(seq->depthFactor(), 1000.0);
  EXPECT_NEAR(seq->timestamps()[30], 1.0, 1e-12);  // i / 30 s
  const Frame f0 = seq->frame(0);
  ASSERT_TRUE(f0.T_world_cam.has_value());
  // frame-000000.pose.txt, row 0: 0.9093129 0.27262229 -0.31422433 -0.34045634. The stored
  // rotation is orthonormal to ~1e-4 only; the loader projects it onto SO(3).
  EXPECT_NEAR(f0.T_world_cam->linear()(0, 0), 0.9093129, 1e-4);
  EXPECT_NEAR(f0.T_world_cam->linear()(0, 1), 0.27262229, 1e-4);
  EXPECT_NEAR(f0.T_world_cam->translation().x(), -0.34045634, 1e-9);
  EXPECT_NEAR(f0.T_world_cam->translation().z(), 0.29656917, 1e-9);
  // Depth = raw millimetres / 1000.
  const ImageU16 raw = readPNG16(f0.depth_path);
  for (int y = 0; y < 480; y += 37)
    for (int x = 0; x < 640; x += 41) {
      const uint16_t r = raw.at(x, y);
      const float want = (r == 0 || r == 65535) ? 0.0f : static_cast<float>(r / 1000.0);
      ASSERT_FLOAT_EQ(f0.depth.at(x, y), want);
    }
  EXPECT_EQ(seq->groundTruth().size(), 400u);
  EXPECT_NO_THROW(seq->frame(399));
  EXPECT_THROW(seq->frame(400), std::out_of_range);
  // Real multi-view consistency: KinectFusion poses and raw Kinect depth agree to a few percent
  // (7-Scenes RGB and depth are not registered; frames 10 apart are ~0.3 s apart).
  const Frame f10 = seq->frame(10);
  const double err = medianReprojectionDepthError(*seq, f0, f10, 4);
  EXPECT_LT(err, 0.03);
  // The inverse convention (treating the pose files as world-to-camera) must be far worse.
  Frame a_inv = f0, b_inv = f10;
  a_inv.T_world_cam = f0.T_world_cam->inverse();
  b_inv.T_world_cam = f10.T_world_cam->inverse();
  EXPECT_GT(medianReprojectionDepthError(*seq, a_inv, b_inv, 4), 2 * err);
}

namespace {
// A tiny TUM folder from the two shared freiburg2 frames. The folder name contains "freiburg2"
// so that the default freiburg2 calibration applies.
std::string makeTumFolder(const std::string& name) {
  const std::string dir = freshDir(name + "_freiburg2");
  fs::create_directories(dir + "/rgb");
  fs::create_directories(dir + "/depth");
  for (const char* f : {"1.png", "2.png"}) {
    fs::copy_file(kTum2 + "/rgb/" + f, dir + "/rgb/" + f);
    fs::copy_file(kTum2 + "/depth/" + f, dir + "/depth/" + f);
  }
  // rgb 101.0 has no depth within 0.02 s (nearest 101.05) and must be dropped; 100.5 pairs with
  // 100.49 (0.01 s) although 100.515 is also within 0.02 s (greedy takes the nearest).
  writeText(dir + "/rgb.txt", "# color images\n# timestamp filename\n100.000 rgb/1.png\n100.500 rgb/2.png\n101.000 rgb/1.png\n");
  writeText(dir + "/depth.txt", "# depth maps\n100.015 depth/1.png\n100.490 depth/2.png\n100.515 depth/1.png\n101.050 depth/2.png\n");
  writeText(dir + "/groundtruth.txt",
            "# timestamp tx ty tz qx qy qz qw\n"
            "99.990 0 0 0 0 0 0 1\n100.010 0.2 0 0 0 0 0 1\n"
            "100.490 1 1 1 0 0 0 1\n100.510 1 1 2 0 0 0 1\n");
  return dir;
}
}  // namespace

TEST(Tum, AssociatesByNearestTimestampAndInterpolatesGroundTruth) {
  if (!fs::exists(kTum2)) GTEST_SKIP() << "no shared data";
  const std::string dir = makeTumFolder("tum_assoc");
  const auto seq = openSequence("tum", dir);
  ASSERT_EQ(seq->size(), 2u);
  EXPECT_DOUBLE_EQ(seq->record(0).timestamp, 100.0);
  EXPECT_DOUBLE_EQ(seq->record(0).depth_timestamp, 100.015);
  EXPECT_DOUBLE_EQ(seq->record(1).depth_timestamp, 100.49);
  EXPECT_EQ(fs::path(seq->record(1).rgb_path).filename(), "2.png");
  // Default freiburg2 calibration (README of the shared data).
  EXPECT_DOUBLE_EQ(seq->intrinsics().fx, 520.908620);
  EXPECT_DOUBLE_EQ(seq->intrinsics().cy, 249.701764);
  EXPECT_TRUE(seq->intrinsics().hasDistortion());
  EXPECT_DOUBLE_EQ(seq->depthFactor(), 5000.0);
  const Frame f = seq->frame(0);
  EXPECT_EQ(f.rgb.width(), 640);
  const ImageU16 raw = readPNG16(f.depth_path);
  size_t valid = 0;
  for (int y = 0; y < 480; y += 7)
    for (int x = 0; x < 640; x += 7) {
      const uint16_t r = raw.at(x, y);
      ASSERT_FLOAT_EQ(f.depth.at(x, y), r == 0 ? 0.0f : static_cast<float>(r / 5000.0));
      valid += r != 0;
    }
  EXPECT_GT(valid, 1000u);
  // GT at 100.0: halfway between x = 0 and x = 0.2; at 100.5: halfway between z = 1 and 2.
  ASSERT_TRUE(f.T_world_cam.has_value());
  EXPECT_NEAR(f.T_world_cam->translation().x(), 0.1, 1e-9);
  ASSERT_TRUE(seq->record(1).T_world_cam.has_value());
  EXPECT_NEAR(seq->record(1).T_world_cam->translation().z(), 1.5, 1e-9);
  EXPECT_EQ(seq->rawGroundTruth().size(), 4u);
  EXPECT_EQ(seq->groundTruth().size(), 2u);
}

TEST(Tum, AssociationFileCameraYamlAndDepthFactorOptions) {
  if (!fs::exists(kTum2)) GTEST_SKIP() << "no shared data";
  const std::string dir = makeTumFolder("tum_assocfile");
  writeText(dir + "/associations.txt", "200.0 rgb/2.png 200.01 depth/2.png\n200.5 rgb/1.png 200.5 depth/1.png\n");
  writeText(dir + "/cam.yaml",
            "%YAML:1.0\nCamera.fx: 500.0\nCamera.fy: 501.0\nCamera.cx: 320.0\nCamera.cy: 240.0\n"
            "Camera.width: 640\nCamera.height: 480\nDepthMapFactor: 5208.0\n");
  SequenceOptions o;
  o.association_file = "associations.txt";
  o.camera_file = "cam.yaml";
  const auto seq = openSequence("tum", dir, o);
  ASSERT_EQ(seq->size(), 2u);
  EXPECT_EQ(fs::path(seq->record(0).rgb_path).filename(), "2.png");
  EXPECT_DOUBLE_EQ(seq->intrinsics().fx, 500.0);
  EXPECT_FALSE(seq->intrinsics().hasDistortion());
  EXPECT_DOUBLE_EQ(seq->depthFactor(), 5208.0);  // from the yaml
  EXPECT_FALSE(seq->record(0).T_world_cam.has_value());  // GT covers 99.99-100.51 only
  {
    // A relative camera file that exists from the working directory (the usual command line,
    // e.g. cfg/orb_slam3/tum_fr2.yaml) is used as given, not looked up inside the sequence folder.
    const fs::path cwd = fs::current_path();
    fs::current_path(fs::path(dir).parent_path());
    SequenceOptions rel = o;
    rel.camera_file = (fs::path(dir).filename() / "cam.yaml").string();
    rel.association_file = (fs::path(dir).filename() / "associations.txt").string();
    const auto seq_rel = openSequence("tum", dir, rel);
    fs::current_path(cwd);
    EXPECT_DOUBLE_EQ(seq_rel->intrinsics().fx, 500.0);
    EXPECT_EQ(seq_rel->size(), 2u);
  }
  o.depth_factor = 5000.0;  // explicit option wins over the yaml
  EXPECT_DOUBLE_EQ(openSequence("tum", dir, o)->depthFactor(), 5000.0);
  const Frame f2 = openSequence("tum", dir, o)->frame(1);
  const Frame f1 = seq->frame(1);
  // Same raw depth, different factors: depth ratio 5208 / 5000.
  for (int i = 0; i < 640 * 480; i += 997)
    if (f1.depth.vector()[static_cast<size_t>(i)] > 0) {
      ASSERT_NEAR(f2.depth.vector()[static_cast<size_t>(i)] / f1.depth.vector()[static_cast<size_t>(i)], 5208.0 / 5000.0, 1e-5);
    }
}
