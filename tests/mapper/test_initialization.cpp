// Seeding and scale rules against closed forms and a brute-force oracle.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <random>
#include <vector>

#include "cuda_rasterizer/rasterizer.h"
#include "gaussian_mapper/initialization.h"
#include "tests/support/intrinsics.h"

using namespace geogs;
using namespace geogs::mapper;

namespace {

PinholeIntrinsics testCamera() {
  PinholeIntrinsics K = geogs::test::pinhole(40, 30, 52.0, 48.0, 19.5, 14.5);  // fx != fy so that the mean focal matters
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

TEST(DepthSeeding, ValidPixelsGiveTheSameSeedsWithoutTheSelection) {
  // ED's path: pixels known to be inside with valid depth skip the selection and give the same seeds, in order.
  const PinholeIntrinsics K = testCamera();
  torch::manual_seed(8);
  torch::Tensor depth = torch::rand({K.height, K.width}) * 3 + 0.5;
  depth[4][7] = 0.0f;  // one invalid pixel, among the requested ones below
  const torch::Tensor rgb = torch::rand({3, K.height, K.width});
  const torch::Tensor px = torch::tensor({{5, 3}, {7, 4}, {0, 0}, {39, 29}, {12, 20}, {5, 3}}, torch::kInt64);
  const Eigen::Isometry3d T_world_cam = somePose();
  const GaussianSeeds all = seedsFromDepthAtPixels(depth, rgb, px, K, T_world_cam, 2, SeedingOptions{});
  ASSERT_EQ(all.size(), 5);  // (7, 4) dropped; the repeated (5, 3) kept twice
  const torch::Tensor valid = torch::tensor({{5, 3}, {0, 0}, {39, 29}, {12, 20}, {5, 3}}, torch::kInt64);
  const GaussianSeeds direct = seedsAtValidDepthPixels(depth, rgb, valid, K, T_world_cam, 2);
  EXPECT_TRUE(torch::equal(all.points_in_world, direct.points_in_world));
  EXPECT_TRUE(torch::equal(all.colors, direct.colors));
  EXPECT_TRUE(torch::equal(all.depths, direct.depths));
  EXPECT_TRUE(torch::equal(all.spacing_px, direct.spacing_px));
  EXPECT_FLOAT_EQ(direct.depths[3].item<float>(), depth[20][12].item<float>());
  for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(direct.colors[2][c].item<float>(), rgb[c][29][39].item<float>());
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

TEST(MapPointSeeds, SelectKeepsTheMaskedRowsOfEveryFieldInOrder) {
  // GaussianSeeds::select against torch's masked index of each field (the reference), 23 rows, a random mask.
  torch::manual_seed(3);
  const int64_t n = 23;
  GaussianSeeds s;
  s.points_in_world = torch::rand({n, 3});
  s.colors = torch::rand({n, 3});
  s.depths = torch::rand({n}) + 1.0f;
  s.mean_focal = torch::rand({n}) * 100.0f;
  s.source_keyframe = torch::randint(0, 1000, {n}, torch::kInt64);
  s.spacing_px = torch::rand({n}) * 5.0f;
  const torch::Tensor mask = torch::rand({n}) < 0.5;
  const int64_t kept = mask.sum().item<int64_t>();
  ASSERT_GT(kept, 0);
  ASSERT_LT(kept, n);
  const GaussianSeeds t = s.select(mask);
  ASSERT_EQ(t.size(), kept);
  EXPECT_TRUE(torch::equal(t.points_in_world, s.points_in_world.index({mask})));
  EXPECT_TRUE(torch::equal(t.colors, s.colors.index({mask})));
  EXPECT_TRUE(torch::equal(t.depths, s.depths.index({mask})));
  EXPECT_TRUE(torch::equal(t.mean_focal, s.mean_focal.index({mask})));
  EXPECT_TRUE(torch::equal(t.source_keyframe, s.source_keyframe.index({mask})));
  EXPECT_TRUE(torch::equal(t.spacing_px, s.spacing_px.index({mask})));
  EXPECT_EQ(s.select(torch::zeros({n}, torch::kBool)).size(), 0);
}

TEST(GridPixels, CoversTheImageWithStride) {
  const torch::Tensor g = gridPixels(40, 30, 8, torch::kCPU);
  // u in {4, 12, 20, 28, 36}, v in {4, 12, 20, 28}.
  ASSERT_EQ(g.size(0), 20);
  EXPECT_EQ(g.index({torch::indexing::Slice(), 0}).max().item<int64_t>(), 36);
  EXPECT_EQ(g.index({torch::indexing::Slice(), 1}).max().item<int64_t>(), 28);
  EXPECT_EQ(g.min().item<int64_t>(), 4);
}

// ---- CS's coverage rule for lambda (our extension) ----

TEST(CoverageLambda, DefaultCoverageIsThePapersLambdaOnPerPixelSeeds) {
  // The default c = 1 - exp(-0.2 pi) was chosen so that seeds one pixel apart at o0 = 0.1 get the paper's
  // lambda = 1; lambda scales linearly with the spacing.
  SeedingOptions so;
  const torch::Tensor s = torch::tensor({1.0f, 4.0f, 8.0f});
  const torch::Tensor l = coverageLambda(s, so.initial_opacity, so.cs_coverage);
  EXPECT_NEAR(l[0].item<float>(), 1.0, 2e-4);
  EXPECT_NEAR(l[1].item<float>(), 4.0, 1e-3);
  EXPECT_NEAR(l[2].item<float>(), 8.0, 2e-3);
  // Solving c = 1 - exp(-2 pi o0 lambda^2 / s^2) back.
  for (double c : {0.3, 0.6, 0.9})
    for (double o0 : {0.05, 0.1, 0.3}) {
      const double lam = coverageLambda(torch::tensor({3.0f}), o0, c)[0].item<float>();
      EXPECT_NEAR(1.0 - std::exp(-2.0 * M_PI * o0 * lam * lam / 9.0), c, 1e-5) << c << " " << o0;
    }
}

TEST(CoverageLambda, RenderedCoverageOfALatticeMatchesTheTarget) {
  // Oracle: the CPU rasterizer. Seeds on a square lattice of step s px on a fronto-parallel plane at depth
  // d, scale lambda d / f from the rule, opacity o0; the rendered alpha away from the border must be c.
  // The model's two approximations (prod (1 - a) ~ exp(-sum a); the lattice sum ~ the integral) and the
  // rasterizer's 0.3 px^2 low-pass and 1/255 cut-off leave a few per cent: measured +0.014 to +0.029.
  const int W = 96, H = 96;
  const float f = 80.0f, d = 2.0f;
  for (double s : {3.0, 6.0})
    for (double c : {0.47, 0.7, 0.9}) {
      const double o0 = 0.1;
      const double lam = coverageLambda(torch::tensor({static_cast<float>(s)}), o0, c)[0].item<float>();
      std::vector<float> means, scales, rots, ops, sh;
      for (double v = -20; v < H + 20; v += s)
        for (double u = -20; u < W + 20; u += s) {
          means.insert(means.end(), {static_cast<float>((u - W / 2.0) * d / f), static_cast<float>((v - H / 2.0) * d / f), d});
          const float sc = static_cast<float>(lam * d / f);
          scales.insert(scales.end(), {sc, sc, sc});
          rots.insert(rots.end(), {1, 0, 0, 0});
          ops.push_back(static_cast<float>(o0));
          sh.insert(sh.end(), {1, 1, 1});
        }
      raster::CameraParams cam;
      cam.width = W;
      cam.height = H;
      cam.fx = cam.fy = f;
      cam.cx = W / 2.0f;
      cam.cy = H / 2.0f;
      raster::RasterSettings rs;
      raster::GaussianInputs<float> in;
      in.num_gaussians = static_cast<int>(ops.size());
      in.means = means.data();
      in.scales = scales.data();
      in.rotations = rots.data();
      in.opacities = ops.data();
      in.sh = sh.data();
      std::vector<float> color(3 * W * H), alpha(W * H);
      raster::RenderOutputs<float> out;
      out.color = color.data();
      out.alpha = alpha.data();
      raster::forwardCpu(cam, rs, in, out);
      double sum = 0;
      int cnt = 0;
      for (int v = 16; v < H - 16; ++v)
        for (int u = 16; u < W - 16; ++u, ++cnt) sum += alpha[v * W + u];
      // Both approximations err towards more coverage (ln(1 - a) < -a; the low-pass widens each splat).
      EXPECT_GE(sum / cnt, c) << "s " << s << " c " << c << " lambda " << lam;
      EXPECT_LE(sum / cnt, c + 0.035) << "s " << s << " c " << c << " lambda " << lam;
    }
}

TEST(CoverageLambda, FootprintIsTheImageSpacingOfTheSeeds) {
  // Seeds back-projected from a regular pixel grid of step 4: every interior seed's footprint is 4 px
  // (its 3 nearest neighbours are 4 px away); the union with coincident copies is clamped at 1 px.
  PinholeIntrinsics K = testCamera();
  const Eigen::Isometry3d T_world_cam = somePose();
  const torch::Tensor depth = torch::rand({K.height, K.width}) + 1.0f;
  const torch::Tensor rgb = torch::rand({3, K.height, K.width});
  SeedingOptions so;
  GaussianSeeds grid = seedsFromDepthAtPixels(depth, rgb, gridPixels(K.width, K.height, 4, torch::kCPU), K,
                                              T_world_cam, 1, so);
  const int64_t n = grid.size();
  ASSERT_EQ(n, 10 * 7);  // u = 2, 6, ..., 38; v = 2, 6, ..., 26
  // Default: sqrt(area / count).
  EXPECT_FLOAT_EQ(grid.spacing_px[0].item<float>(), static_cast<float>(std::sqrt(40.0 * 30.0 / 70.0)));
  setFootprintSpacing({&grid}, T_world_cam.inverse(), K, 3);
  for (int row = 0; row < 7; ++row)
    for (int col = 0; col < 10; ++col) {
      const bool corner = (row == 0 || row == 6) && (col == 0 || col == 9);
      // A corner's third neighbour is the diagonal one: sqrt((16 + 16 + 32) / 3).
      const float want = corner ? std::sqrt(64.0f / 3.0f) : 4.0f;
      EXPECT_NEAR(grid.spacing_px[row * 10 + col].item<float>(), want, 2e-3f) << row << " " << col;
    }
  // Two grids offset by 2 px along u: nearest neighbours at 2, 2, and 4 px -> sqrt((4 + 4 + 16) / 3).
  torch::Tensor shifted = gridPixels(K.width, K.height, 4, torch::kCPU);
  shifted.index_put_({torch::indexing::Slice(), 0}, shifted.index({torch::indexing::Slice(), 0}) + 2);
  GaussianSeeds other = seedsFromDepthAtPixels(depth, rgb, shifted, K, T_world_cam, 1, so);
  GaussianSeeds again = seedsFromDepthAtPixels(depth, rgb, gridPixels(K.width, K.height, 4, torch::kCPU), K,
                                               T_world_cam, 1, so);
  setFootprintSpacing({&again, &other}, T_world_cam.inverse(), K, 3);
  // Interior seed of the first grid: u = 18, v = 14 (row 3, column 4).
  EXPECT_NEAR(again.spacing_px[3 * 10 + 4].item<float>(), std::sqrt(24.0f / 3.0f), 2e-3f);
  // Coincident copies: the nearest neighbour is at 0 px, then 4, 4 -> sqrt(32 / 3); clamped at >= 1 anyway.
  GaussianSeeds copy = seedsFromDepthAtPixels(depth, rgb, gridPixels(K.width, K.height, 4, torch::kCPU), K,
                                              T_world_cam, 1, so);
  GaussianSeeds copy2 = copy;
  copy2.spacing_px = copy.spacing_px.clone();
  setFootprintSpacing({&copy, &copy2}, T_world_cam.inverse(), K, 1);
  EXPECT_FLOAT_EQ(copy.spacing_px[3 * 10 + 4].item<float>(), 1.0f);
}

TEST(CoverageLambda, InitialScalesFollowTheRule) {
  PinholeIntrinsics K = testCamera();
  const torch::Tensor depth = torch::full({K.height, K.width}, 2.0f);
  const torch::Tensor rgb = torch::rand({3, K.height, K.width});
  SeedingOptions so;
  so.scale_rule = ScaleInitRule::kCameraAware;
  so.cs_lambda_rule = CsLambdaRule::kCoverage;
  so.cs_coverage = 0.8;
  GaussianSeeds g = seedsFromDepthAtPixels(depth, rgb, gridPixels(K.width, K.height, 5, torch::kCPU), K,
                                           Eigen::Isometry3d::Identity(), 0, so);
  setFootprintSpacing({&g}, Eigen::Isometry3d::Identity(), K, 3);
  const double lam = 5.0 * std::sqrt(-std::log(0.2) / (2 * M_PI * 0.1));
  const torch::Tensor scales = initialScales(g, so);
  EXPECT_NEAR(scales[9].item<float>(), lam * 2.0 / 50.0, 1e-5);
  so.cs_lambda_rule = CsLambdaRule::kFixed;
  EXPECT_FLOAT_EQ(initialScales(g, so)[9].item<float>(), 2.0f / 50.0f);
}

// The coverage rule's footprint uses an exact grid k-NN in the image; it must give the k-d tree's values bit for
// bit (the refactor keeps every output byte-identical), on the point sets the mapper meets and on awkward ones.
namespace {
/// The grid search's doubles equal the k-d tree's bit for bit (the first difference named otherwise).
void expectBitIdentical(const std::vector<double>& tree, const std::vector<double>& grid, int k) {
  ASSERT_EQ(tree.size(), grid.size());
  size_t differ = 0, first = tree.size();
  for (size_t i = 0; i < tree.size(); ++i)
    if (std::memcmp(&tree[i], &grid[i], sizeof(double)) != 0 && differ++ == 0) first = i;
  EXPECT_EQ(differ, 0u) << "k " << k << ", n " << tree.size() << ": first at " << first << ": "
                        << (first < tree.size() ? std::to_string(tree[first]) + " vs " + std::to_string(grid[first]) : "-");
}
}  // namespace

TEST(FootprintKnn, GridSearchEqualsTheKdTreeBitForBit) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> U(-0.5f, 639.5f), V(-0.5f, 479.5f);
  std::normal_distribution<float> N(0.f, 3.f);
  std::vector<std::vector<float>> sets;
  for (int n : {2, 3, 4, 5, 40, 5000, 60000}) {  // uniform, incl. fewer points than k + 1
    std::vector<float> p;
    for (int i = 0; i < n; ++i) p.insert(p.end(), {U(rng), V(rng)});
    sets.push_back(p);
  }
  {  // integer pixels with duplicates (an ED step's drawn pixels re-projected, map points on keypoints)
    std::vector<float> p;
    std::uniform_int_distribution<int> X(0, 639), Y(0, 479);
    for (int i = 0; i < 20000; ++i) p.insert(p.end(), {static_cast<float>(X(rng)), static_cast<float>(Y(rng))});
    for (int i = 0; i < 2000; ++i) p.insert(p.end(), {p[2 * i], p[2 * i + 1]});
    sets.push_back(p);
  }
  {  // tight clusters far apart, and a regular lattice (many equal distances)
    std::vector<float> p;
    for (int c = 0; c < 30; ++c) {
      const float cu = U(rng), cv = V(rng);
      for (int i = 0; i < 200; ++i) p.insert(p.end(), {cu + N(rng), cv + N(rng)});
    }
    for (int y = 0; y < 480; y += 7)
      for (int x = 0; x < 640; x += 7) p.insert(p.end(), {static_cast<float>(x) + 0.25f, static_cast<float>(y)});
    sets.push_back(p);
  }
  {  // all points on one line, and all coincident
    std::vector<float> line, same;
    for (int i = 0; i < 3000; ++i) line.insert(line.end(), {U(rng), 100.f});
    for (int i = 0; i < 50; ++i) same.insert(same.end(), {12.5f, 7.f});
    sets.push_back(line);
    sets.push_back(same);
  }
  for (int k : {1, 3, 8}) {
    for (const auto& p : sets) {
      const size_t n = p.size() / 2;
      const std::vector<double> tree = geogs::mapper::detail::meanSquaredKnnDistances2dKdTree(p.data(), n, k);
      const std::vector<double> grid = geogs::mapper::detail::meanSquaredKnnDistances2dGrid(p.data(), n, k);
      expectBitIdentical(tree, grid, k);
    }
  }
}

TEST(SeedKnn, GridSearchEqualsTheKdTreeBitForBit3d) {
  // The seeding k-NN's clouds: points on surfaces (back-projected depth), map points, duplicates where a
  // keypoint's depth was seeded twice, a far outlier that stretches the bounding box.
  std::mt19937 rng(12);
  std::uniform_real_distribution<float> U(-2.f, 2.f), D(0.5f, 4.f);
  std::normal_distribution<float> N(0.f, 0.01f);
  std::vector<std::vector<float>> sets;
  for (int n : {2, 3, 4, 5, 40, 5000}) {  // uniform in a box, incl. fewer points than k + 1
    std::vector<float> p;
    for (int i = 0; i < n; ++i) p.insert(p.end(), {U(rng), U(rng), D(rng)});
    sets.push_back(p);
  }
  {  // a room: floor, two walls and a table top sampled as a depth camera sees them, with noise
    std::vector<float> p;
    for (int i = 0; i < 6000; ++i) p.insert(p.end(), {U(rng), 1.2f + N(rng), D(rng)});
    for (int i = 0; i < 6000; ++i) p.insert(p.end(), {U(rng), U(rng) * 0.6f, 4.f + N(rng)});
    for (int i = 0; i < 4000; ++i) p.insert(p.end(), {-2.f + N(rng), U(rng) * 0.6f, D(rng)});
    for (int i = 0; i < 3000; ++i) p.insert(p.end(), {U(rng) * 0.3f, 0.4f + N(rng), 2.f + U(rng) * 0.2f});
    for (int i = 0; i < 1000; ++i) p.insert(p.end(), {p[3 * i], p[3 * i + 1], p[3 * i + 2]});  // duplicates
    p.insert(p.end(), {30.f, -5.f, 39.f});  // one far point (depth up to 40 m is accepted)
    sets.push_back(p);
  }
  {  // a regular lattice on a plane (many equal distances), points on one line, all coincident
    std::vector<float> lattice, line, same;
    for (int y = 0; y < 60; ++y)
      for (int x = 0; x < 80; ++x) lattice.insert(lattice.end(), {0.05f * x, 0.05f * y, 2.f});
    for (int i = 0; i < 3000; ++i) line.insert(line.end(), {U(rng), 0.5f, 1.5f});
    for (int i = 0; i < 50; ++i) same.insert(same.end(), {0.25f, -0.5f, 1.f});
    sets.push_back(lattice);
    sets.push_back(line);
    sets.push_back(same);
  }
  for (int k : {1, 3, 8}) {
    for (const auto& p : sets) {
      const size_t n = p.size() / 3;
      const std::vector<double> tree = geogs::mapper::detail::meanSquaredKnnDistances3dKdTree(p.data(), n, k);
      const std::vector<double> grid = geogs::mapper::detail::meanSquaredKnnDistances3dGrid(p.data(), n, k);
      expectBitIdentical(tree, grid, k);
    }
  }
}
