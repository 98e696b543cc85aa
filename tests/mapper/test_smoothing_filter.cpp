// 3D smoothing filter (Mip-Splatting eq. 7-9; MapperTrainingOptions::smoothing_filter_3d): the per-Gaussian
// variance against its closed form, the filtered scales/opacities against the covariance identities, the
// baked PLY-ready model against the filtered render (CPU rasterizer as the oracle), and the opacity
// factor's gradient against finite differences.
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "gaussian_mapper/gaussian_model.h"
#include "gaussian_mapper/rasterize_function.h"
#include "gaussian_mapper/smoothing_filter.h"
#include "tests/support/intrinsics.h"

namespace geogs::mapper {
namespace {

PinholeIntrinsics camera(int w = 64, int h = 48, double f = 50) {
  PinholeIntrinsics k = geogs::test::pinhole(w, h, f, f, w / 2.0, h / 2.0);
  return k;
}

Eigen::Isometry3d cameraAt(double z) {  // camera at (0, 0, z) looking along +z of the world
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  T_world_cam.translation() = Eigen::Vector3d(0, 0, z);
  return T_world_cam.inverse();
}

TEST(SmoothingFilter, VarianceIsSharpestViewPixelFootprintSquared) {
  // Means at world z = 2 and 3 on the axis, one far off-axis (seen by no view), one behind both views.
  const torch::Tensor means =
      torch::tensor({0.0, 0.0, 2.0, 0.1, 0.0, 3.0, 50.0, 0.0, 2.0, 0.0, 0.0, -5.0}, torch::kFloat64).view({4, 3});
  // View A at z = 0 (f 50), view B at z = 1 (f 100): depths A 2 / 3, B 1 / 2.
  std::vector<SmoothingView> views = {{cameraAt(0.0), camera(64, 48, 50)}, {cameraAt(1.0), camera(64, 48, 100)}};
  const double c = 0.2;
  const torch::Tensor var = smoothingFilterVariance(means, views, c, 0.01);
  ASSERT_EQ(var.size(0), 4);
  ASSERT_EQ(var.size(1), 1);
  const auto v = [&](int i) { return var[i][0].item<double>(); };
  // Point 0: min(2/50, 1/100) = 0.01; point 1: min(3/50, 2/100) = 0.02.
  EXPECT_NEAR(v(0), c * 0.01 * 0.01, 1e-12);
  EXPECT_NEAR(v(1), c * 0.02 * 0.02, 1e-12);
  // Unseen points (outside every frustum + 15% margin; behind every camera): the largest seen variance.
  EXPECT_NEAR(v(2), v(1), 1e-12);
  EXPECT_NEAR(v(3), v(1), 1e-12);
  // Only view A: point 0 -> (2/50)^2 c.
  const torch::Tensor varA = smoothingFilterVariance(means, {views[0]}, c, 0.01);
  EXPECT_NEAR(varA[0][0].item<double>(), c * 0.04 * 0.04, 1e-12);
  // No view at all: no filter.
  EXPECT_EQ(smoothingFilterVariance(means, {}, c, 0.01).abs().sum().item<double>(), 0.0);
  EXPECT_THROW(smoothingFilterVariance(means, views, 0.0, 0.01), InputError);
  EXPECT_THROW(smoothingFilterVariance(means.view({-1}), views, c, 0.01), InputError);
}

GaussianModel twoGaussians() {
  GaussianModel m(0, torch::kCPU, torch::kFloat64);
  m.add(torch::tensor({0.0, 0.0, 2.0, 0.05, 0.02, 2.5}, torch::kFloat64).view({2, 3}),
        torch::tensor({0.8, 0.2, 0.1, 0.1, 0.5, 0.9}, torch::kFloat64).view({2, 3}),
        torch::tensor({0.02, 0.005, 0.001, 0.03, 0.03, 0.002}, torch::kFloat64).view({2, 3}),
        torch::tensor({0.7, 0.9}, torch::kFloat64), int64_t{0});
  return m;
}

TEST(SmoothingFilter, ScalesAndOpacityFollowTheCovarianceIdentities) {
  GaussianModel m = twoGaussians();
  const torch::Tensor var = torch::tensor({1e-4, 4e-6}, torch::kFloat64).view({2, 1});
  m.setSmoothingVariance(var);
  const torch::Tensor s = m.scales().detach(), rs = m.renderScales().detach();
  const torch::Tensor o = m.opacities().detach(), ro = m.renderOpacities().detach();
  for (int i = 0; i < 2; ++i) {
    double det = 1, det_f = 1;
    for (int a = 0; a < 3; ++a) {
      const double si = s[i][a].item<double>(), v = var[i][0].item<double>();
      EXPECT_NEAR(rs[i][a].item<double>(), std::sqrt(si * si + v), 1e-15);  // eigenvalues of S + var I
      det *= si * si;
      det_f *= si * si + v;
    }
    EXPECT_NEAR(ro[i][0].item<double>(), o[i][0].item<double>() * std::sqrt(det / det_f), 1e-14);
  }
  // Off: the raw activations.
  m.setSmoothingVariance(torch::Tensor());
  EXPECT_TRUE(torch::equal(m.renderScales().detach(), s));
  // A variance of the wrong row count is refused, and so is rendering with a filter gone stale by a
  // size change (density control must set it again).
  GaussianModel g = twoGaussians();
  EXPECT_THROW(g.setSmoothingVariance(torch::zeros({3, 1}, torch::kFloat64)), InputError);
  g.setSmoothingVariance(var);
  g.add(torch::tensor({0.0, 0.1, 2.0}, torch::kFloat64).view({1, 3}), torch::full({1, 3}, 0.5, torch::kFloat64),
        torch::full({1, 3}, 0.01, torch::kFloat64), torch::tensor({0.5}, torch::kFloat64), int64_t{0});
  EXPECT_THROW(g.render(makeCameraParams(camera(), Eigen::Isometry3d::Identity())), InputError);
}

TEST(SmoothingFilter, BakedModelRendersLikeTheFilteredOne) {
  GaussianModel m = twoGaussians();
  m.setSmoothingVariance(torch::tensor({2e-5, 1e-5}, torch::kFloat64).view({2, 1}));
  const raster::CameraParams cam = makeCameraParams(camera(), Eigen::Isometry3d::Identity());
  torch::NoGradGuard no_grad;
  const torch::Tensor filtered = m.render(cam).color;
  const GaussianModel baked = m.withSmoothingBaked();
  EXPECT_FALSE(baked.smoothingVariance().defined());
  const torch::Tensor baked_img = baked.render(cam).color;
  EXPECT_LT((filtered - baked_img).abs().max().item<double>(), 1e-9);
  // The filter changes the image (a thin Gaussian gets wider and fainter), and the original is untouched.
  GaussianModel plain = twoGaussians();
  EXPECT_GT((plain.render(cam).color - filtered).abs().max().item<double>(), 1e-3);
  EXPECT_TRUE(m.smoothingVariance().defined());
}

TEST(SmoothingFilter, OpacityFactorGradientMatchesFiniteDifferences) {
  GaussianModel m = twoGaussians();
  m.setSmoothingVariance(torch::tensor({1e-5, 3e-6}, torch::kFloat64).view({2, 1}));
  const torch::Tensor w = torch::tensor({0.3, -1.2}, torch::kFloat64).view({2, 1});
  torch::Tensor loss = (m.renderOpacities() * w).sum() + m.renderScales().sum();
  loss.backward();
  const torch::Tensor g = m.logScales().grad().clone();
  const double h = 1e-6;
  for (int i = 0; i < 2; ++i)
    for (int a = 0; a < 3; ++a) {
      auto eval = [&](double d) {
        torch::NoGradGuard no_grad;
        m.logScales()[i][a].add_(d);
        const double v = ((m.renderOpacities() * w).sum() + m.renderScales().sum()).item<double>();
        m.logScales()[i][a].sub_(d);
        return v;
      };
      const double fd = (eval(h) - eval(-h)) / (2 * h);
      EXPECT_NEAR(g[i][a].item<double>(), fd, 1e-6 * std::max(1.0, std::abs(fd))) << i << "," << a;
    }
}

}  // namespace
}  // namespace geogs::mapper
