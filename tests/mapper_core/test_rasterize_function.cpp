// The autograd rasterize function: finite differences in double THROUGH the function for every
// input and every output, equality with the CPU reference's backward, the NDC means2d gradient,
// closed forms, culling and input validation.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <vector>

#include "core/error.h"
#include "cuda_rasterizer/rasterizer.h"
#include "gaussian_mapper/gaussian_model.h"
#include "gaussian_mapper/rasterize_function.h"
#include "test_util.h"
#include "tests/support/intrinsics.h"

namespace geogs::mapper {
namespace {

using test::Scene;

constexpr int kW = 40, kH = 30;

struct Weights {
  torch::Tensor color, depth, alpha;
};

Weights randomWeights(uint64_t seed) {
  torch::manual_seed(seed);
  const auto o = torch::TensorOptions().dtype(torch::kFloat64);
  return {torch::randn({3, kH, kW}, o), torch::randn({1, kH, kW}, o), torch::randn({1, kH, kW}, o)};
}

raster::RasterSettings settingsFor(int degree, int k) {
  raster::RasterSettings s;
  s.sh_degree = degree;
  s.sh_coeffs = k;
  s.background[0] = 0.2f;
  s.background[1] = 0.5f;
  s.background[2] = 0.9f;
  return s;
}

// Which outputs reach the loss. kAll: L = <W_c, color> + <W_d, depth> + <W_a, alpha>; the single
// modes use only one output, so the other outputs' incoming gradients are undefined (the backward
// must treat them as zero) and each output's gradient path is checked on its own.
enum class Reach { kAll, kColor, kDepth, kAlpha };

torch::Tensor lossOf(const RenderResult& r, const Weights& w, Reach reach = Reach::kAll) {
  switch (reach) {
    case Reach::kColor: return (r.color * w.color).sum();
    case Reach::kDepth: return (r.depth * w.depth).sum();
    case Reach::kAlpha: return (r.alpha * w.alpha).sum();
    default: return (r.color * w.color).sum() + (r.depth * w.depth).sum() + (r.alpha * w.alpha).sum();
  }
}

// The CPU reference's view of a double scene (the tensors must outlive it).
raster::GaussianInputs<double> referenceInputs(const Scene& s) {
  raster::GaussianInputs<double> in;
  in.num_gaussians = static_cast<int>(s.means.size(0));
  in.means = s.means.data_ptr<double>();
  in.scales = s.scales.data_ptr<double>();
  in.rotations = s.rotations.data_ptr<double>();
  in.opacities = s.opacities.data_ptr<double>();
  in.sh = s.sh.data_ptr<double>();
  return in;
}

double lossValue(const Scene& s, const raster::CameraParams& cam, const raster::RasterSettings& set, const Weights& w,
                 Reach reach) {
  torch::NoGradGuard ng;
  return lossOf(rasterizeGaussians(s.means, s.scales, s.rotations, s.opacities, s.sh, torch::Tensor(), cam, set), w, reach)
      .item<double>();
}

class RasterizeFiniteDifferences : public ::testing::TestWithParam<Reach> {};

TEST_P(RasterizeFiniteDifferences, EveryInputInDouble) {
  const Reach reach = GetParam();
  const int n = 4, k = 16;
  Scene s = test::randomScene(n, k, torch::kFloat64, 11, 0.35f);
  const raster::CameraParams cam = test::frontCamera(kW, kH);
  const raster::RasterSettings set = settingsFor(3, k);
  const Weights w = randomWeights(12);

  Scene leaf = s;
  for (torch::Tensor* t : {&leaf.means, &leaf.scales, &leaf.rotations, &leaf.opacities, &leaf.sh})
    *t = t->clone().requires_grad_(true);
  const RenderResult r =
      rasterizeGaussians(leaf.means, leaf.scales, leaf.rotations, leaf.opacities, leaf.sh, torch::Tensor(), cam, set);
  ASSERT_TRUE(r.visibility.all().item<bool>()) << "fixture: every Gaussian must be visible";
  lossOf(r, w, reach).backward();

  const double h = 1e-6;  // central differences: truncation O(h^2), round-off O(eps |L| / h)
  struct Input {
    const char* name;
    torch::Tensor Scene::*field;
    bool depends;  // false: this input cannot affect the reached output (gradient must be exactly 0)
  };
  // Depth and alpha do not depend on the colours (SH).
  const Input inputs[] = {{"means", &Scene::means, true},
                          {"scales", &Scene::scales, true},
                          {"rotations", &Scene::rotations, true},
                          {"opacities", &Scene::opacities, true},
                          {"sh", &Scene::sh, reach == Reach::kAll || reach == Reach::kColor}};
  for (const Input& in : inputs) {
    const torch::Tensor analytic = (leaf.*(in.field)).grad().reshape({-1});
    const int64_t m = analytic.numel();
    double max_ref = 0.0;
    for (int64_t i = 0; i < m; ++i) {
      Scene plus = s, minus = s;
      plus.*(in.field) = (s.*(in.field)).clone();
      minus.*(in.field) = (s.*(in.field)).clone();
      (plus.*(in.field)).view({-1})[i] += h;
      (minus.*(in.field)).view({-1})[i] -= h;
      const double fd = (lossValue(plus, cam, set, w, reach) - lossValue(minus, cam, set, w, reach)) / (2 * h);
      const double ad = analytic[i].item<double>();
      max_ref = std::max(max_ref, std::abs(fd));
      EXPECT_NEAR(ad, fd, 1e-5 * std::max(1.0, std::abs(fd))) << in.name << "[" << i << "]";
    }
    if (in.depends) {
      EXPECT_GT(max_ref, 1e-3) << in.name << ": gradient must not vanish in this fixture";
    } else {
      EXPECT_EQ(analytic.abs().max().item<double>(), 0.0) << in.name;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(AllOutputs, RasterizeFiniteDifferences,
                         ::testing::Values(Reach::kAll, Reach::kColor, Reach::kDepth, Reach::kAlpha));

TEST(RasterizeFunction, GradientsEqualTheCpuReferenceBackward) {
  const int n = 30, k = 9;
  Scene s = test::randomScene(n, k, torch::kFloat64, 21, 0.6f);
  const raster::CameraParams cam = test::frontCamera(kW, kH);
  const raster::RasterSettings set = settingsFor(2, k);
  const Weights w = randomWeights(22);
  Scene leaf = s;
  for (torch::Tensor* t : {&leaf.means, &leaf.scales, &leaf.rotations, &leaf.opacities, &leaf.sh})
    *t = t->clone().requires_grad_(true);
  const RenderResult r =
      rasterizeGaussians(leaf.means, leaf.scales, leaf.rotations, leaf.opacities, leaf.sh, torch::Tensor(), cam, set);
  lossOf(r, w).backward();

  // Direct call of the reference with dL/dcolor = W_c etc.
  const raster::GaussianInputs<double> in = referenceInputs(s);
  const auto o = torch::TensorOptions().dtype(torch::kFloat64);
  torch::Tensor color = torch::empty({3, kH, kW}, o), depth = torch::empty({1, kH, kW}, o),
                alpha = torch::empty({1, kH, kW}, o);
  torch::Tensor radii = torch::empty({n}, torch::kInt32);
  raster::forwardCpu<double>(cam, set, in,
                             {color.data_ptr<double>(), depth.data_ptr<double>(), alpha.data_ptr<double>(),
                              radii.data_ptr<int32_t>()});
  EXPECT_TRUE(torch::equal(color, r.color.detach()));
  EXPECT_TRUE(torch::equal(depth, r.depth.detach()));
  EXPECT_TRUE(torch::equal(alpha, r.alpha.detach()));
  EXPECT_TRUE(torch::equal(radii, r.radii));
  EXPECT_TRUE(torch::equal(radii > 0, r.visibility));
  torch::Tensor dm = torch::empty({n, 3}, o), ds = torch::empty({n, 3}, o), dr = torch::empty({n, 4}, o),
                dop = torch::empty({n, 1}, o), dsh = torch::empty({n, k, 3}, o), dm2 = torch::empty({n, 2}, o);
  raster::backwardCpu<double>(cam, set, in, {w.color.data_ptr<double>(), w.depth.data_ptr<double>(), w.alpha.data_ptr<double>()},
                              {dm.data_ptr<double>(), ds.data_ptr<double>(), dr.data_ptr<double>(), dop.data_ptr<double>(),
                               dsh.data_ptr<double>(), dm2.data_ptr<double>()});
  EXPECT_TRUE(torch::equal(dm, leaf.means.grad()));
  EXPECT_TRUE(torch::equal(ds, leaf.scales.grad()));
  EXPECT_TRUE(torch::equal(dr, leaf.rotations.grad()));
  EXPECT_TRUE(torch::equal(dop, leaf.opacities.grad()));
  EXPECT_TRUE(torch::equal(dsh, leaf.sh.grad()));
  ASSERT_TRUE(r.means2d.grad().defined());
  EXPECT_TRUE(torch::equal(dm2, r.means2d.grad()));
}

TEST(RasterizeFunction, AbsMeans2dSettingReachesTheBackward) {
  // The settings travel to backward packed in a tensor: with abs_means2d_grad the means2d handle receives the
  // reference's per-pixel absolute sums, and every parameter gradient is the one without the switch.
  const int n = 30, k = 1;
  Scene s = test::randomScene(n, k, torch::kFloat64, 41, 0.6f);
  const raster::CameraParams cam = test::frontCamera(kW, kH);
  const Weights w = randomWeights(42);
  raster::RasterSettings set = settingsFor(0, k);
  auto run = [&](bool abs_grad) {
    set.abs_means2d_grad = abs_grad;
    Scene leaf = s;
    for (torch::Tensor* t : {&leaf.means, &leaf.scales, &leaf.rotations, &leaf.opacities, &leaf.sh})
      *t = t->clone().requires_grad_(true);
    const RenderResult r =
        rasterizeGaussians(leaf.means, leaf.scales, leaf.rotations, leaf.opacities, leaf.sh, torch::Tensor(), cam, set);
    lossOf(r, w).backward();
    return std::make_pair(r.means2d.grad(), leaf.means.grad());
  };
  const auto [m2_abs, means_abs] = run(true);
  const auto [m2, means_plain] = run(false);
  const raster::GaussianInputs<double> in = referenceInputs(s);
  const auto o = torch::TensorOptions().dtype(torch::kFloat64);
  torch::Tensor dm = torch::empty({n, 3}, o), ds = torch::empty({n, 3}, o), dr = torch::empty({n, 4}, o),
                dop = torch::empty({n, 1}, o), dsh = torch::empty({n, k, 3}, o), dm2 = torch::empty({n, 2}, o);
  raster::RasterSettings abs_set = settingsFor(0, k);
  abs_set.abs_means2d_grad = true;
  raster::backwardCpu<double>(cam, abs_set, in,
                              {w.color.data_ptr<double>(), w.depth.data_ptr<double>(), w.alpha.data_ptr<double>()},
                              {dm.data_ptr<double>(), ds.data_ptr<double>(), dr.data_ptr<double>(),
                               dop.data_ptr<double>(), dsh.data_ptr<double>(), dm2.data_ptr<double>()});
  EXPECT_TRUE(torch::equal(dm2, m2_abs));
  EXPECT_FALSE(torch::equal(m2_abs, m2));
  EXPECT_TRUE(torch::all(m2_abs >= m2.abs() - 1e-12).item<bool>());
  EXPECT_TRUE(torch::equal(means_abs, means_plain));
}

TEST(RasterizeFunction, Means2dGradientIsNdcImageGradient) {
  // A Gaussian on the optical axis (x = y = 0) with axis-aligned covariance: there the EWA
  // Jacobian's x/z terms vanish to first order, so dL/dmean_x = dL/du * fx / z only, and the NDC
  // gradient must be dL/du * W / 2 = dL/dmean_x * z / fx * W / 2 (same for y with fy, H).
  const auto o = torch::TensorOptions().dtype(torch::kFloat64);
  raster::CameraParams cam = test::frontCamera(kW, kH);
  const double z = 2.5;
  torch::Tensor means = torch::tensor({0.0, 0.0, z}, o).view({1, 3}).requires_grad_(true);
  torch::Tensor scales = torch::tensor({0.06, 0.09, 0.05}, o).view({1, 3});
  torch::Tensor rot = torch::tensor({1.0, 0.0, 0.0, 0.0}, o).view({1, 4});
  torch::Tensor op = torch::full({1, 1}, 0.7, o);
  torch::Tensor sh = torch::full({1, 1, 3}, 0.8, o);
  const Weights w = randomWeights(31);
  const RenderResult r = rasterizeGaussians(means, scales, rot, op, sh, torch::Tensor(), cam, settingsFor(0, 1));
  lossOf(r, w).backward();
  const torch::Tensor g2 = r.means2d.grad();
  const torch::Tensor g3 = means.grad();
  EXPECT_GT(std::abs(g2[0][0].item<double>()), 1e-3);
  EXPECT_NEAR(g2[0][0].item<double>(), g3[0][0].item<double>() * z / double(cam.fx) * kW / 2, 1e-9);
  EXPECT_NEAR(g2[0][1].item<double>(), g3[0][1].item<double>() * z / double(cam.fy) * kH / 2, 1e-9);
}

TEST(RasterizeFunction, ClosedFormCentrePixels) {
  const auto o = torch::TensorOptions().dtype(torch::kFloat64);
  const raster::CameraParams cam = test::frontCamera(kW, kH);
  const raster::RasterSettings set = settingsFor(0, 1);
  // Gaussian 1 at depth 2 projects exactly onto pixel (12, 9); Gaussian 2 behind it (depth 3)
  // onto the same pixel. Tiny isotropic scales: the centre pixel sees the peak alpha only.
  const int u = 12, v = 9;
  auto at = [&](double zz) {
    return std::vector<double>{(u - double(cam.cx)) * zz / double(cam.fx), (v - double(cam.cy)) * zz / double(cam.fy), zz};
  };
  const std::vector<double> p1 = at(2.0), p2 = at(3.0);
  torch::Tensor means = torch::tensor({p1[0], p1[1], p1[2], p2[0], p2[1], p2[2]}, o).view({2, 3});
  torch::Tensor scales = torch::full({2, 3}, 0.01, o);
  torch::Tensor rot = torch::tensor({1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0}, o).view({2, 4});
  const double a1 = 0.6, a2 = 0.5;
  torch::Tensor op = torch::tensor({a1, a2}, o).view({2, 1});
  const double c1[3] = {0.9, 0.1, 0.3}, c2[3] = {0.2, 0.8, 0.6};
  torch::Tensor sh = torch::empty({2, 1, 3}, o);
  for (int c = 0; c < 3; ++c) {
    sh[0][0][c] = (c1[c] - 0.5) / raster::kShC0;
    sh[1][0][c] = (c2[c] - 0.5) / raster::kShC0;
  }
  torch::NoGradGuard ng;
  // One Gaussian: colour = a c + (1 - a) bg, depth = a z, alpha = a.
  RenderResult one = rasterizeGaussians(means.narrow(0, 0, 1), scales.narrow(0, 0, 1), rot.narrow(0, 0, 1),
                                        op.narrow(0, 0, 1), sh.narrow(0, 0, 1), torch::Tensor(), cam, set);
  for (int c = 0; c < 3; ++c)
    EXPECT_NEAR(one.color[c][v][u].item<double>(), a1 * c1[c] + (1 - a1) * double(set.background[c]), 1e-6);
  EXPECT_NEAR(one.depth[0][v][u].item<double>(), a1 * 2.0, 1e-6);
  EXPECT_NEAR(one.alpha[0][v][u].item<double>(), a1, 1e-6);
  // Two: c1 a1 + c2 a2 (1 - a1) + (1 - a1)(1 - a2) bg, whatever the input order.
  for (bool swap : {false, true}) {
    const torch::Tensor idx = swap ? torch::tensor({1, 0}) : torch::tensor({0, 1});
    RenderResult two = rasterizeGaussians(means.index_select(0, idx), scales, rot, op.index_select(0, idx),
                                          sh.index_select(0, idx), torch::Tensor(), cam, set);
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(two.color[c][v][u].item<double>(),
                  c1[c] * a1 + c2[c] * a2 * (1 - a1) + (1 - a1) * (1 - a2) * double(set.background[c]), 1e-6);
    EXPECT_NEAR(two.alpha[0][v][u].item<double>(), 1 - (1 - a1) * (1 - a2), 1e-6);
    EXPECT_NEAR(two.depth[0][v][u].item<double>(), 2.0 * a1 + 3.0 * a2 * (1 - a1), 1e-6);
  }
  // Far from both: pure background, zero alpha.
  EXPECT_NEAR(one.color[2][kH - 1][kW - 1].item<double>(), double(set.background[2]), 1e-12);
  EXPECT_EQ(one.alpha[0][kH - 1][kW - 1].item<double>(), 0.0);
}

TEST(RasterizeFunction, CulledGaussiansAreInvisibleAndGetNoGradient) {
  const auto o = torch::TensorOptions().dtype(torch::kFloat64);
  const raster::CameraParams cam = test::frontCamera(kW, kH);
  // Behind the camera, and far outside the image to the right.
  torch::Tensor means = torch::tensor({0.0, 0.0, -2.0, 50.0, 0.0, 2.0}, o).view({2, 3}).requires_grad_(true);
  torch::Tensor scales = torch::full({2, 3}, 0.05, o), rot = torch::tensor({1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0}, o).view({2, 4});
  torch::Tensor op = torch::full({2, 1}, 0.5, o), sh = torch::ones({2, 1, 3}, o);
  const RenderResult r = rasterizeGaussians(means, scales, rot, op, sh, torch::Tensor(), cam, settingsFor(0, 1));
  EXPECT_EQ(r.radii.scalar_type(), torch::kInt32);
  EXPECT_FALSE(r.visibility.any().item<bool>());
  EXPECT_EQ(r.alpha.abs().max().item<double>(), 0.0);
  lossOf(r, randomWeights(41)).backward();
  EXPECT_EQ(means.grad().abs().max().item<double>(), 0.0);
}

TEST(RasterizeFunction, EmptySceneRendersBackground) {
  const auto o = torch::TensorOptions().dtype(torch::kFloat32);
  const raster::CameraParams cam = test::frontCamera(kW, kH);
  const RenderResult r = rasterizeGaussians(torch::zeros({0, 3}, o), torch::zeros({0, 3}, o), torch::zeros({0, 4}, o),
                                            torch::zeros({0, 1}, o), torch::zeros({0, 1, 3}, o), torch::Tensor(), cam,
                                            settingsFor(0, 1));
  EXPECT_EQ(r.color.sizes(), (std::vector<int64_t>{3, kH, kW}));
  EXPECT_FLOAT_EQ(r.color[1][3][4].item<float>(), 0.5f);
  EXPECT_EQ(r.radii.numel(), 0);
}

TEST(RasterizeFunction, FloatMatchesDouble) {
  Scene sd = test::randomScene(40, 4, torch::kFloat64, 51, 0.6f);
  const raster::CameraParams cam = test::frontCamera(kW, kH);
  const raster::RasterSettings set = settingsFor(1, 4);
  torch::NoGradGuard ng;
  const RenderResult rd = rasterizeGaussians(sd.means, sd.scales, sd.rotations, sd.opacities, sd.sh, {}, cam, set);
  const RenderResult rf = rasterizeGaussians(sd.means.to(torch::kFloat32), sd.scales.to(torch::kFloat32),
                                             sd.rotations.to(torch::kFloat32), sd.opacities.to(torch::kFloat32),
                                             sd.sh.to(torch::kFloat32), {}, cam, set);
  EXPECT_EQ(rf.color.scalar_type(), torch::kFloat32);
  EXPECT_LT((rf.color.to(torch::kFloat64) - rd.color).abs().max().item<double>(), 1e-4);
}

TEST(RasterizeFunction, BadInputsAreInputErrorsNamingTheArgument) {
  Scene s = test::randomScene(5, 1, torch::kFloat32, 61);
  const raster::CameraParams cam = test::frontCamera(kW, kH);
  const raster::RasterSettings set = settingsFor(0, 1);
  auto message = [&](const std::function<void()>& f) -> std::string {
    try {
      f();
    } catch (const InputError& e) {
      return e.what();
    }
    return "<no InputError>";
  };
  EXPECT_NE(message([&] { rasterizeGaussians(s.means, s.scales.narrow(0, 0, 4), s.rotations, s.opacities, s.sh, {}, cam, set); })
                .find("scales"),
            std::string::npos);
  EXPECT_NE(message([&] { rasterizeGaussians(s.means, s.scales, s.rotations.to(torch::kFloat64), s.opacities, s.sh, {}, cam, set); })
                .find("rotations dtype"),
            std::string::npos);
  raster::RasterSettings bad = set;
  bad.sh_degree = 1;  // needs 4 coefficients, sh has 1
  EXPECT_NE(message([&] { rasterizeGaussians(s.means, s.scales, s.rotations, s.opacities, s.sh, {}, cam, bad); }).find("sh_coeffs"),
            std::string::npos);
  raster::CameraParams bad_cam = cam;
  bad_cam.fx = -1.0f;
  EXPECT_NE(message([&] { rasterizeGaussians(s.means, s.scales, s.rotations, s.opacities, s.sh, {}, bad_cam, set); }).find("fx"),
            std::string::npos);
  EXPECT_NE(message([&] { rasterizeGaussians(s.means, s.scales, s.rotations, s.opacities, s.sh, torch::zeros({5, 3}), cam, set); })
                .find("means2d"),
            std::string::npos);
}

TEST(RasterizeFunction, ModelRenderEqualsLowLevelCallOnActivations) {
  GaussianModel model(3, torch::kCPU, torch::kFloat64);
  Scene s = test::randomScene(12, 1, torch::kFloat64, 71, 0.5f);
  model.add(s.means, torch::rand({12, 3}, torch::kFloat64), s.scales, s.opacities, 0);
  model.oneUpShDegree();
  const raster::CameraParams cam = test::frontCamera(kW, kH);
  const RenderResult a = model.render(cam, std::array<float, 3>{0.1f, 0.2f, 0.3f});
  raster::RasterSettings set = settingsFor(1, 16);
  set.background[0] = 0.1f;
  set.background[1] = 0.2f;
  set.background[2] = 0.3f;
  const RenderResult b = rasterizeGaussians(model.means(), model.scales(), model.rotations(), model.opacities(), model.shs(), {}, cam, set);
  EXPECT_TRUE(torch::equal(a.color, b.color));
  EXPECT_TRUE(torch::equal(a.radii, b.radii));
  raster::RasterSettings too_high;
  too_high.sh_degree = 3;
  GaussianModel low(1, torch::kCPU, torch::kFloat64);
  EXPECT_THROW(low.render(cam, too_high), InputError);
}

TEST(RasterizeFunction, MakeCameraParamsCopiesIntrinsicsAndPose) {
  PinholeIntrinsics k = geogs::test::pinhole(64, 48, 50, 51, 31.5, 23.5);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0, 1, 0)).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.1, -0.2, 0.3);
  const raster::CameraParams c = makeCameraParams(k, T);
  EXPECT_EQ(c.width, 64);
  EXPECT_FLOAT_EQ(c.fy, 51.0f);
  EXPECT_FLOAT_EQ(c.T_cam_world[2], static_cast<float>(T.linear()(0, 2)));
  EXPECT_FLOAT_EQ(c.T_cam_world[7], -0.2f);
  EXPECT_NO_THROW(c.Check());
}

}  // namespace
}  // namespace geogs::mapper
