// Error-guided densification: residual, depth-edge score and candidate rules against closed forms; the
// sampling distribution against pi ∝ e with a chi-square test over many seeded draws.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <set>

#include "gaussian_mapper/error_guided_densification.h"
#include "gaussian_mapper/initialization.h"
#include "tests/support/intrinsics.h"

using namespace geogs;
using namespace geogs::mapper;

namespace {

/// Upper quantile of chi-square(df) by the Wilson-Hilferty approximation, z the normal quantile.
double chiSquareQuantile(int df, double z) {
  const double k = df;
  const double a = 1.0 - 2.0 / (9.0 * k) + z * std::sqrt(2.0 / (9.0 * k));
  return k * a * a * a;
}

struct Scene {
  torch::Tensor rendered, target, depth;
  torch::Tensor expected_candidates;  // built by hand, independently of the code under test
};

/// 12 x 10 image. Residual e(u, v) = 0.005 + 0.01 * ((u + 2 v) % 9), 0.005..0.085, with hand-set
/// exclusions: e <= tau on some pixels, invalid depth on some, a depth step (edge) along one column.
Scene makeScene() {
  const int H = 10, W = 12;
  Scene s;
  s.target = torch::full({3, H, W}, 0.5f);
  s.rendered = s.target.clone();
  s.depth = torch::full({H, W}, 2.0f);
  s.expected_candidates = torch::zeros({H, W}, torch::kBool);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      const float e = 0.005f + 0.01f * static_cast<float>((u + 2 * v) % 9);
      // Put the whole residual into the red channel: the L1 norm over channels (paper, default) is then e.
      s.rendered[0][v][u] = 0.5f + e;
    }
  // Depth step of 1 m between columns 7 and 8: g(7, v) = 1 > delta = 0.5 (forward difference to u+1).
  s.depth.index_put_({torch::indexing::Slice(), torch::indexing::Slice(8, torch::indexing::None)}, 3.0f);
  // Invalid depth: zero and NaN; their left/upper neighbours see an invalid neighbour (edge, +inf).
  s.depth[4][3] = 0.0f;
  s.depth[6][5] = std::numeric_limits<float>::quiet_NaN();
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      const float e = 0.005f + 0.01f * static_cast<float>((u + 2 * v) % 9);
      bool ok = e > 0.02f;  // tau = 0.02; e takes values 0.005, 0.015, 0.025, ... (none near tau)
      if (u == 7) ok = false;                                  // depth edge to the right
      if ((v == 4 && u == 3) || (v == 6 && u == 5)) ok = false;  // invalid depth itself
      if ((v == 4 && u == 2) || (v == 3 && u == 3)) ok = false;  // neighbour (u+1 / v+1) invalid
      if ((v == 6 && u == 4) || (v == 5 && u == 5)) ok = false;
      s.expected_candidates[v][u] = ok;
    }
  return s;
}

}  // namespace

TEST(ErrorGuided, ResidualIsL1NormOverChannelsOrItsMean) {
  const torch::Tensor a = torch::tensor({0.1f, 0.5f, 0.9f}).reshape({3, 1, 1});
  const torch::Tensor b = torch::tensor({0.4f, 0.5f, 0.3f}).reshape({3, 1, 1});
  EXPECT_NEAR(edResidualMap(a, b, EdResidualNorm::kL1)[0][0].item<float>(), 0.3 + 0.0 + 0.6, 1e-6);
  EXPECT_NEAR(edResidualMap(a, b, EdResidualNorm::kMeanRgb)[0][0].item<float>(), (0.3 + 0.0 + 0.6) / 3.0, 1e-6);
  EXPECT_EQ(ErrorGuidedDensificationOptions{}.residual_norm, EdResidualNorm::kL1);  // the paper's definition
}

TEST(ErrorGuided, DepthEdgeScoreIsForwardDifferenceMax) {
  const torch::Tensor d = torch::tensor({{1.0f, 1.2f, 2.0f}, {1.1f, 1.0f, 0.0f}});
  const torch::Tensor g = edDepthEdgeScore(d);
  EXPECT_NEAR(g[0][0].item<float>(), std::max(0.2, 0.1), 1e-6);   // right 0.2, down 0.1
  EXPECT_NEAR(g[0][1].item<float>(), std::max(0.8, 0.2), 1e-6);   // right 0.8, down 0.2
  EXPECT_TRUE(std::isinf(g[0][2].item<float>()));                  // down neighbour invalid
  EXPECT_NEAR(g[1][0].item<float>(), 0.1, 1e-6);                   // right only (last row)
  EXPECT_TRUE(std::isinf(g[1][1].item<float>()));                  // right neighbour invalid
  EXPECT_FLOAT_EQ(g[1][2].item<float>(), 0.0f);                    // corner: no forward neighbours
}

TEST(ErrorGuided, CandidatesRespectTauDeltaAndInvalidDepth) {
  const Scene s = makeScene();
  ErrorGuidedDensificationOptions o;
  const torch::Tensor e = edResidualMap(s.rendered, s.target, o.residual_norm);
  const torch::Tensor c = edCandidateMask(e, s.depth, o, 1e-10, 40.0);
  EXPECT_TRUE(torch::equal(c, s.expected_candidates))
      << "got " << c.sum().item<int64_t>() << " expected " << s.expected_candidates.sum().item<int64_t>();
}

TEST(ErrorGuided, SamplesHalfOfTheCandidatesDistinctAndInsideV) {
  const Scene s = makeScene();
  ErrorGuidedDensificationOptions o;
  const torch::Tensor e = edResidualMap(s.rendered, s.target, o.residual_norm);
  const torch::Tensor c = edCandidateMask(e, s.depth, o, 1e-10, 40.0);
  const int64_t nv = c.sum().item<int64_t>();
  ASSERT_GT(nv, 20);
  for (uint64_t seed : {1ull, 2ull, 3ull}) {
    const torch::Tensor uv = edSamplePixels(e, c, o, seed);
    EXPECT_EQ(uv.size(0), static_cast<int64_t>(std::ceil(0.5 * static_cast<double>(nv))));
    std::set<std::pair<int64_t, int64_t>> seen;
    for (int64_t i = 0; i < uv.size(0); ++i) {
      const int64_t u = uv[i][0].item<int64_t>(), v = uv[i][1].item<int64_t>();
      EXPECT_TRUE(s.expected_candidates[v][u].item<bool>()) << u << "," << v;
      EXPECT_TRUE(seen.insert({u, v}).second) << "pixel drawn twice: " << u << "," << v;
    }
  }
  // The cap (ours); 0, the default, is the paper's rule without one.
  o.max_spawn_per_step = 5;
  EXPECT_EQ(edSamplePixels(e, c, o, 1).size(0), 5);
  EXPECT_EQ(edSampleCount(1000000, ErrorGuidedDensificationOptions()), 500000);
  // Same seed, same draw (deterministic mode).
  o.max_spawn_per_step = 20000;
  EXPECT_TRUE(torch::equal(edSamplePixels(e, c, o, 42), edSamplePixels(e, c, o, 42)));
}

TEST(ErrorGuided, DrawsEqualTorchMultinomialWithoutReplacement) {
  // The draw avoids torch::multinomial's device reads; on the CPU it must be the same draw, pixel for pixel
  // and in the same order, for the same generator seed (the reference: libtorch's own sampler).
  torch::manual_seed(3);
  const int H = 40, W = 56;
  const torch::Tensor e = torch::rand({H, W}) * 2.0f;
  const torch::Tensor c = (e > 0.8f) & (torch::rand({H, W}) > 0.2f);
  ErrorGuidedDensificationOptions o;
  for (uint64_t seed : {5ull, 6ull, 1234ull}) {
    const torch::Tensor uv = edSamplePixels(e, c, o, seed);
    const int64_t n = uv.size(0);
    ASSERT_EQ(n, edSampleCount(c.sum().item<int64_t>(), o));
    const torch::Tensor weights = torch::where(c, e, torch::zeros_like(e)).reshape({-1});
    const torch::Tensor ref = torch::multinomial(weights, n, /*replacement=*/false,
                                                 makeSeededGenerator(torch::Device(torch::kCPU), seed));
    const torch::Tensor flat = uv.select(1, 1) * W + uv.select(1, 0);
    EXPECT_TRUE(torch::equal(flat, ref)) << "seed " << seed;
  }
}

TEST(ErrorGuided, DrawsFollowTheResidualDistributionChiSquare) {
  // With one draw per step the drawn pixel has probability e / sum_V e exactly; over many seeded draws the
  // counts must pass a chi-square goodness-of-fit test at p = 1e-4, and must FAIL one against the uniform
  // distribution on V (so the test has power: uniform sampling over the candidates would be caught).
  const Scene s = makeScene();
  ErrorGuidedDensificationOptions o;
  o.max_spawn_per_step = 1;
  const torch::Tensor e = edResidualMap(s.rendered, s.target, o.residual_norm);
  const torch::Tensor c = edCandidateMask(e, s.depth, o, 1e-10, 40.0);
  const int H = 10, W = 12;
  std::vector<int> counts(H * W, 0);
  const int draws = 12000;
  for (int k = 0; k < draws; ++k) {
    const torch::Tensor uv = edSamplePixels(e, c, o, static_cast<uint64_t>(k) + 1000);
    ASSERT_EQ(uv.size(0), 1);
    ++counts[uv[0][1].item<int64_t>() * W + uv[0][0].item<int64_t>()];
  }
  double sum_e = 0;
  int nv = 0;
  for (int i = 0; i < H * W; ++i)
    if (s.expected_candidates.reshape({-1})[i].item<bool>()) {
      sum_e += e.reshape({-1})[i].item<double>();
      ++nv;
    }
  double chi2 = 0, chi2_uniform = 0;
  for (int i = 0; i < H * W; ++i) {
    if (!s.expected_candidates.reshape({-1})[i].item<bool>()) {
      EXPECT_EQ(counts[i], 0) << "non-candidate pixel drawn";
      continue;
    }
    const double p = e.reshape({-1})[i].item<double>() / sum_e;
    const double expect = p * draws;
    chi2 += (counts[i] - expect) * (counts[i] - expect) / expect;
    const double expect_u = static_cast<double>(draws) / nv;
    chi2_uniform += (counts[i] - expect_u) * (counts[i] - expect_u) / expect_u;
  }
  const double crit = chiSquareQuantile(nv - 1, 3.719);  // z for upper tail 1e-4
  EXPECT_LT(chi2, crit) << "df " << nv - 1;
  EXPECT_GT(chi2_uniform, crit) << "the test cannot tell pi ∝ e from uniform";
}

TEST(ErrorGuided, SeedsBackProjectAtObservedDepthWithObservedColour) {
  const Scene s = makeScene();
  PinholeIntrinsics K = geogs::test::pinhole(12, 10, 10.0, 10.0, 5.5, 4.5);
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  T_world_cam.translation() = Eigen::Vector3d(1, 2, 3);
  ErrorGuidedDensificationOptions o;
  SeedingOptions so;
  const EdStepResult r = errorGuidedSeeds(s.rendered, s.target, s.depth, K, T_world_cam, 5, o, so, 7);
  EXPECT_EQ(r.num_candidates, s.expected_candidates.sum().item<int64_t>());
  ASSERT_EQ(r.seeds.size(), static_cast<int64_t>(std::ceil(0.5 * static_cast<double>(r.num_candidates))));
  for (int64_t i = 0; i < r.seeds.size(); ++i) {
    const float z = r.seeds.points_in_world[i][2].item<float>() - 3.0f;  // camera z = depth
    EXPECT_NEAR(z, r.seeds.depths[i].item<float>(), 1e-5);
    EXPECT_NEAR(r.seeds.colors[i][0].item<float>(), 0.5f, 1e-6);  // colour from I, not from I_hat
    EXPECT_EQ(r.seeds.source_keyframe[i].item<int64_t>(), 5);
  }
}

TEST(ErrorGuided, FootprintAtTheDrawnPixelsEqualsTheReprojectedFootprint) {
  // The mapper takes an ED step's footprint (coverage rule) from the drawn pixels instead of re-projecting
  // the back-projected seeds: the two must agree up to the float rounding of back-projection and
  // re-projection. A 64 x 48 view, depth 1.2-2.9 m with holes, random residual, a general pose.
  torch::manual_seed(11);
  const int H = 48, W = 64;
  const PinholeIntrinsics K = geogs::test::pinhole(W, H, 58.5, 58.0, 31.7, 23.4);
  const torch::Tensor target = torch::rand({3, H, W});
  const torch::Tensor rendered = torch::rand({3, H, W});
  // A slanted plane (no depth edges) with 10 % holes.
  const torch::Tensor u = torch::arange(W, torch::kFloat32).view({1, W}), v = torch::arange(H, torch::kFloat32).view({H, 1});
  torch::Tensor depth = (1.2f + 0.02f * u + 0.01f * v).contiguous();
  depth.masked_fill_(torch::rand({H, W}) < 0.1, 0.0f);
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  T_world_cam.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.3, -1.0, 0.5).normalized()).toRotationMatrix();
  T_world_cam.translation() = Eigen::Vector3d(1.5, -0.4, 2.2);
  ErrorGuidedDensificationOptions o;
  o.residual_threshold = 0.05;
  SeedingOptions so;
  const EdStepResult r = errorGuidedSeeds(rendered, target, depth, K, T_world_cam, 3, o, so, 5);
  const int64_t n = r.seeds.size();
  ASSERT_GT(n, 500);
  ASSERT_EQ(r.pixels_uv.sizes(), (std::vector<int64_t>{n, 2}));
  // Row i of pixels_uv is seed i's pixel: the seed's depth is the depth there.
  for (int64_t i = 0; i < n; ++i)
    ASSERT_EQ(r.seeds.depths[i].item<float>(),
              depth[r.pixels_uv[i][1].item<int64_t>()][r.pixels_uv[i][0].item<int64_t>()].item<float>());
  GaussianSeeds at_pixels = r.seeds, reprojected = r.seeds;
  setFootprintSpacingAtPixels(at_pixels, r.pixels_uv, 3);
  setFootprintSpacing({&reprojected}, T_world_cam.inverse(), K, 3);
  const torch::Tensor diff = (at_pixels.spacing_px - reprojected.spacing_px).abs();
  EXPECT_LT(diff.max().item<float>(), 5e-5f);  // measured 9e-6
  // Not the fallback sqrt(area / n): the footprint varies with the local draw density.
  EXPECT_GT((at_pixels.spacing_px - r.seeds.spacing_px).abs().max().item<float>(), 0.1f);
  // A set of <= k seeds keeps its spacing.
  GaussianSeeds few = r.seeds.head(3);
  const torch::Tensor before = few.spacing_px.clone();
  setFootprintSpacingAtPixels(few, r.pixels_uv.narrow(0, 0, 3), 3);
  EXPECT_TRUE(torch::equal(few.spacing_px, before));
}

TEST(ErrorGuided, SeedsHeadKeepsTheFirstRowsOfEveryField) {
  const Scene s = makeScene();
  const EdStepResult r = errorGuidedSeeds(s.rendered, s.target, s.depth, geogs::test::pinhole(12, 10, 10.0, 10.0, 5.5, 4.5),
                                          Eigen::Isometry3d::Identity(), 2, ErrorGuidedDensificationOptions(),
                                          SeedingOptions(), 9);
  const int64_t n = r.seeds.size();
  ASSERT_GT(n, 4);
  const GaussianSeeds h = r.seeds.head(4);
  ASSERT_EQ(h.size(), 4);
  EXPECT_TRUE(torch::equal(h.points_in_world, r.seeds.points_in_world.narrow(0, 0, 4)));
  EXPECT_TRUE(torch::equal(h.colors, r.seeds.colors.narrow(0, 0, 4)));
  EXPECT_TRUE(torch::equal(h.depths, r.seeds.depths.narrow(0, 0, 4)));
  EXPECT_TRUE(torch::equal(h.mean_focal, r.seeds.mean_focal.narrow(0, 0, 4)));
  EXPECT_TRUE(torch::equal(h.source_keyframe, r.seeds.source_keyframe.narrow(0, 0, 4)));
  EXPECT_TRUE(torch::equal(h.spacing_px, r.seeds.spacing_px.narrow(0, 0, 4)));
  EXPECT_EQ(r.seeds.head(n + 5).size(), n);
  EXPECT_EQ(r.seeds.head(0).size(), 0);
}

TEST(ErrorGuided, DownsampleFactorIsTheSmallestThatBoundsTheFocalLength) {
  // k = the smallest integer with f / k <= max_focal_px, f = (fx + fy) / 2.
  auto k = [](double fx, double fy, double max_focal) {
    return edDownsampleFactor(geogs::test::pinhole(640, 480, fx, fy, 320, 240), max_focal);
  };
  EXPECT_EQ(k(585, 585, 0), 1);         // 0: the training resolution (the paper)
  EXPECT_EQ(k(146.25, 146.25, 160), 1);  // 7-Scenes at 1/4: already at most 160 px
  EXPECT_EQ(k(292.5, 292.5, 160), 2);    // 1/2: 146.25 after k = 2
  EXPECT_EQ(k(585, 585, 160), 4);        // full: 585 / 3 = 195 > 160, 585 / 4 = 146.25
  EXPECT_EQ(k(640, 640, 160), 4);        // exactly 4 x the bound: 160 <= 160
  EXPECT_EQ(k(641, 641, 160), 5);
  EXPECT_EQ(k(500, 540, 130), 4);        // mean focal 520: 130 <= 130
  EXPECT_EQ(k(100, 100, 1), 100);
}

TEST(ErrorGuided, WorkingViewIsTheKeyframeBoxDownsampledByTheFactor) {
  const int W = 8, H = 6;
  torch::Tensor image = torch::rand({3, H, W});
  torch::Tensor depth = torch::full({H, W}, 2.0f);
  depth[0][0] = 0.0f;  // block (0, 0) has three valid pixels: its depth averages those
  depth[0][1] = 3.0f;
  depth[1][0] = 4.0f;
  depth[1][1] = 5.0f;
  depth.index_put_({torch::indexing::Slice(4, 6), torch::indexing::Slice(6, 8)}, 0.0f);  // block (3, 2): none valid
  torch::Tensor mask = torch::ones({1, H, W});
  mask[0][5][7] = 0.0f;
  const PinholeIntrinsics K = geogs::test::pinhole(W, H, 8.0, 8.0, 3.5, 2.5);
  const EdView v = edWorkingView(image, depth, mask, K, 4.0);  // f = 8 -> k = 2
  ASSERT_EQ(v.factor, 2);
  ASSERT_EQ(v.image.sizes(), (std::vector<int64_t>{3, 3, 4}));
  ASSERT_EQ(v.depth.sizes(), (std::vector<int64_t>{3, 4}));
  ASSERT_EQ(v.mask.sizes(), (std::vector<int64_t>{1, 3, 4}));
  for (int c = 0; c < 3; ++c)
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 4; ++x) {
        double sum = 0;
        for (int dy = 0; dy < 2; ++dy)
          for (int dx = 0; dx < 2; ++dx) sum += static_cast<double>(image[c][2 * y + dy][2 * x + dx].item<float>());
        EXPECT_NEAR(v.image[c][y][x].item<float>(), sum / 4, 1e-6);
      }
  EXPECT_NEAR(v.depth[0][0].item<float>(), 4.0f, 1e-6);  // (3 + 4 + 5) / 3: the invalid pixel is left out
  EXPECT_EQ(v.depth[2][3].item<float>(), 0.0f);         // no valid pixel: invalid
  EXPECT_NEAR(v.depth[1][1].item<float>(), 2.0f, 1e-6);
  EXPECT_NEAR(v.mask[0][2][3].item<float>(), 0.75f, 1e-6);
  // Pixel centres: a coarse pixel's centre is the mean of its block's centres, u' = (u + 0.5) / k - 0.5.
  EXPECT_EQ(v.intrinsics.width, 4);
  EXPECT_EQ(v.intrinsics.height, 3);
  EXPECT_NEAR(v.intrinsics.fx, 4.0, 1e-12);
  EXPECT_NEAR(v.intrinsics.cx, (3.5 + 0.5) / 2 - 0.5, 1e-12);
  EXPECT_NEAR(v.intrinsics.cy, (2.5 + 0.5) / 2 - 0.5, 1e-12);
  // Off: the training view itself.
  const EdView same = edWorkingView(image, depth, torch::Tensor(), K, 0.0);
  EXPECT_EQ(same.factor, 1);
  EXPECT_TRUE(torch::equal(same.image, image));
  EXPECT_TRUE(torch::equal(same.depth, depth));
  EXPECT_FALSE(same.mask.defined());
  // A bound that leaves no image is an input error naming the key.
  try {
    (void)edWorkingView(image, depth, mask, K, 1.0);
    ADD_FAILURE() << "expected an input error";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("max_focal_px"), std::string::npos) << e.what();
  }
}
