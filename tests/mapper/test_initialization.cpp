// Seeding and scale rules against closed forms and a brute-force oracle.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "gaussian_mapper/initialization.h"

using namespace geogs;
using namespace geogs::mapper;

namespace {

PinholeIntrinsics testCamera() {
  PinholeIntrinsics K;
  K.width = 40;
  K.height = 30;
  K.fx = 52.0;
  K.fy = 48.0;  // fx != fy so that the mean focal matters
  K.cx = 19.5;
  K.cy = 14.5;
  return K;
}

Eigen::Isometry3d somePose() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1.0, -0.4).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.5, -0.2, 1.3);
  return T;
}

}  // namespace

TEST(CameraAwareScale, EqualsLambdaDepthOverMeanFocal) {
  // Paper Eq. (cone): s = lambda * d / ((fx + fy) / 2), exactly.
  const torch::Tensor d = torch::tensor({0.5f, 1.0f, 2.5f, 7.0f});
  const double fbar = testCamera().meanFocal();  // 50
  ASSERT_DOUBLE_EQ(fbar, 50.0);
  for (double lambda : {1.0, 0.5, 2.0}) {
    const torch::Tensor s = cameraAwareScales(d, torch::full({4}, static_cast<float>(fbar)), lambda);
    for (int i = 0; i < 4; ++i)
      EXPECT_FLOAT_EQ(s[i].item<float>(), static_cast<float>(lambda * static_cast<double>(d[i].item<float>()) / 50.0)) << lambda;
  }
}

TEST(CameraAwareScale, SeedsFromDepthCarryDepthAndFocal) {
  const PinholeIntrinsics K = testCamera();
  const torch::Tensor depth = torch::full({K.height, K.width}, 2.0f);
  const torch::Tensor rgb = torch::rand({3, K.height, K.width});
  const torch::Tensor px = torch::tensor({{3, 4}, {10, 20}}, torch::kInt64);
  SeedingOptions so;
  so.scale_rule = ScaleInitRule::kCameraAware;
  const GaussianSeeds s = seedsFromDepthAtPixels(depth, rgb, px, K, Eigen::Isometry3d::Identity(), 7, so);
  ASSERT_EQ(s.size(), 2);
  const torch::Tensor scales = initialScales(s, so);
  EXPECT_FLOAT_EQ(scales[0].item<float>(), 2.0f / 50.0f);
  EXPECT_FLOAT_EQ(scales[1].item<float>(), 2.0f / 50.0f);
  EXPECT_EQ(s.source_keyframe[0].item<int64_t>(), 7);
  // Observed colour I(u, v): pixel (u=10, v=20).
  for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(s.colors[1][c].item<float>(), rgb[c][20][10].item<float>());
}

TEST(Backprojection, InvertsProjectionThroughThePose) {
  // p_c = d K^-1 [u v 1]; mu = T_wc p_c; projecting mu with T_cw must give back (u, v) and depth d.
  const PinholeIntrinsics K = testCamera();
  const Eigen::Isometry3d T_world_cam = somePose();
  const torch::Tensor uv = torch::tensor({{0.0f, 0.0f}, {13.0f, 7.0f}, {39.0f, 29.0f}});
  const torch::Tensor d = torch::tensor({0.7f, 1.9f, 4.2f});
  const torch::Tensor mu = backprojectPixels(uv, d, K, T_world_cam);
  const Eigen::Isometry3d T_cam_world = T_world_cam.inverse();
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d p_w(mu[i][0].item<float>(), mu[i][1].item<float>(), mu[i][2].item<float>());
    const Eigen::Vector3d p_c = T_cam_world * p_w;
    EXPECT_NEAR(p_c.z(), d[i].item<float>(), 1e-5);
    EXPECT_NEAR(K.fx * p_c.x() / p_c.z() + K.cx, uv[i][0].item<float>(), 1e-4);
    EXPECT_NEAR(K.fy * p_c.y() / p_c.z() + K.cy, uv[i][1].item<float>(), 1e-4);
  }
  // projectToPixels gives the same integer pixels back.
  const torch::Tensor px = projectToPixels(mu, T_cam_world, K);
  ASSERT_EQ(px.size(0), 3);
  EXPECT_EQ(px[1][0].item<int64_t>(), 13);
  EXPECT_EQ(px[1][1].item<int64_t>(), 7);
}

TEST(DepthSeeding, DropsInvalidAndOutOfRangeDepthAndOutsidePixels) {
  const PinholeIntrinsics K = testCamera();
  torch::Tensor depth = torch::full({K.height, K.width}, 1.5f);
  depth[2][3] = 0.0f;                                       // invalid
  depth[5][6] = std::numeric_limits<float>::quiet_NaN();   // invalid
  depth[8][9] = 100.0f;                                     // beyond max_depth
  const torch::Tensor rgb = torch::zeros({3, K.height, K.width});
  const torch::Tensor px = torch::tensor({{3, 2}, {6, 5}, {9, 8}, {-1, 0}, {40, 0}, {1, 1}}, torch::kInt64);
  SeedingOptions so;
  so.max_depth = 40.0;
  const GaussianSeeds s = seedsFromDepthAtPixels(depth, rgb, px, K, Eigen::Isometry3d::Identity(), 0, so);
  ASSERT_EQ(s.size(), 1);  // only (1, 1)
  EXPECT_FLOAT_EQ(s.depths[0].item<float>(), 1.5f);
}

TEST(KnnScale, MatchesBruteForceThreeNearestNeighbours) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> U(-1.0f, 1.0f);
  const int n = 300;
  torch::Tensor pts = torch::empty({n, 3});
  for (int i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) pts[i][c] = U(rng);
  const torch::Tensor s = knnScales(pts, 3, torch::zeros({n}));
  auto a = pts.accessor<float, 2>();
  for (int i = 0; i < n; ++i) {
    std::vector<double> d2;
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      double q = 0;
      for (int c = 0; c < 3; ++c) q += std::pow(static_cast<double>(a[i][c] - a[j][c]), 2);
      d2.push_back(q);
    }
    std::partial_sort(d2.begin(), d2.begin() + 3, d2.end());
    const double expect = std::sqrt(std::max((d2[0] + d2[1] + d2[2]) / 3.0, 1e-7));
    ASSERT_NEAR(s[i].item<float>(), expect, 1e-5 * std::max(1.0, expect)) << i;
  }
}

TEST(KnnScale, DegenerateInputs) {
  // Coincident points: 3DGS clamps the mean squared distance at 1e-7.
  const torch::Tensor same = torch::ones({5, 3});
  const torch::Tensor s = knnScales(same, 3, torch::zeros({5}));
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(s[i].item<float>(), std::sqrt(1e-7), 1e-9);
  // A lone point has no neighbour: the fallback is used.
  const torch::Tensor one = knnScales(torch::zeros({1, 3}), 3, torch::full({1}, 0.25f));
  EXPECT_FLOAT_EQ(one[0].item<float>(), 0.25f);
  // Two points, k = 3: the one available neighbour is used.
  const torch::Tensor two = knnScales(torch::tensor({{0.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 2.0f}}), 3, torch::zeros({2}));
  EXPECT_FLOAT_EQ(two[0].item<float>(), 2.0f);
}

TEST(MapPointSeeds, DepthFromPoseWhenUnknownAndRangeFilter) {
  const PinholeIntrinsics K = testCamera();
  const Eigen::Isometry3d T_cam_world = somePose().inverse();
  std::vector<MapPointSeed> pts(3);
  pts[0].point_in_world = somePose() * Eigen::Vector3d(0.1, 0.0, 2.0);  // depth 2 in the camera
  pts[0].depth_in_keyframe = 0.0;                                      // unknown -> from pose
  pts[0].color = Eigen::Vector3f(0.2f, 0.4f, 1.5f);                     // clamped to 1
  pts[1].point_in_world = somePose() * Eigen::Vector3d(0.0, 0.0, -1.0);  // behind the camera
  pts[2].point_in_world = somePose() * Eigen::Vector3d(0.0, 0.1, 3.0);
  pts[2].depth_in_keyframe = 3.25;  // given depth wins
  SeedingOptions so;
  const GaussianSeeds s = seedsFromMapPoints(pts, T_cam_world, K, 4, so, torch::kCPU);
  ASSERT_EQ(s.size(), 2);
  EXPECT_NEAR(s.depths[0].item<float>(), 2.0, 1e-5);
  EXPECT_FLOAT_EQ(s.depths[1].item<float>(), 3.25f);
  EXPECT_FLOAT_EQ(s.colors[0][2].item<float>(), 1.0f);
  EXPECT_FLOAT_EQ(s.mean_focal[0].item<float>(), 50.0f);
}

TEST(GridPixels, CoversTheImageWithStride) {
  const torch::Tensor g = gridPixels(40, 30, 8, torch::kCPU);
  // u in {4, 12, 20, 28, 36}, v in {4, 12, 20, 28}.
  ASSERT_EQ(g.size(0), 20);
  EXPECT_EQ(g.index({torch::indexing::Slice(), 0}).max().item<int64_t>(), 36);
  EXPECT_EQ(g.index({torch::indexing::Slice(), 1}).max().item<int64_t>(), 28);
  EXPECT_EQ(g.min().item<int64_t>(), 4);
}
