// Density control: clone / split / prune selection, TPD closed form checked by rendering with the
// CPU rasterizer, split geometry (opacity kept, scale / 1.6, children ~ N(mean, Sigma)), optimizer
// alignment across densifyAndPrune, opacity reset, option checks.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "core/error.h"
#include "gaussian_mapper/density_control.h"
#include "gaussian_mapper/gaussian_model.h"
#include "test_util.h"

namespace geogs::mapper {
namespace {

const auto kD = torch::TensorOptions().dtype(torch::kFloat64);

// Sets the densification statistics so that Gaussian i has mean view-space gradient grads[i]
// (one visible view), through the public API.
void setGradients(GaussianModel& m, const torch::Tensor& grads, const torch::Tensor& radii = torch::Tensor()) {
  RenderResult r;
  r.means2d = torch::zeros({m.size(), 2}, kD).requires_grad_(true);
  r.means2d.mutable_grad() = torch::stack({grads, torch::zeros_like(grads)}, 1);
  r.visibility = torch::ones({m.size()}, torch::kBool);
  r.radii = radii.defined() ? radii : torch::full({m.size()}, 3, torch::kInt32);
  m.addDensificationStats(r);
}

// 4 Gaussians, extent 1 -> clone/split boundary 0.01:
//   0: small (0.005), high grad -> clone      1: large (0.05), high grad -> split
//   2: small, low grad -> untouched             3: large, low grad -> untouched
GaussianModel fourGaussians() {
  GaussianModel m(3, torch::kCPU, torch::kFloat64);
  const torch::Tensor means = torch::tensor({0.0, 0.0, 2.0, 0.3, 0.0, 2.0, -0.3, 0.0, 2.0, 0.0, 0.3, 2.0}, kD).view({4, 3});
  const torch::Tensor s = torch::tensor({0.005, 0.05, 0.005, 0.05}, kD).view({4, 1}).expand({4, 3}).contiguous();
  m.add(means, torch::full({4, 3}, 0.5, kD), s, torch::tensor({0.6, 0.4, 0.5, 0.5}, kD), torch::arange(4, torch::kInt64));
  setGradients(m, torch::tensor({1e-3, 1e-3, 1e-5, 1e-5}, kD));
  return m;
}

DensityControlOptions noPrune() {
  DensityControlOptions o;
  o.min_opacity = 0.0;
  o.max_world_size_factor = 0.0;
  return o;
}

TEST(DensityControl, ClonesSmallAndSplitsLargeHighGradientGaussians) {
  GaussianModel m = fourGaussians();
  const DensifySummary s = densifyAndPrune(m, nullptr, noPrune(), 1.0, 7);
  EXPECT_EQ(s.before, 4);
  EXPECT_EQ(s.cloned, 1);
  EXPECT_EQ(s.split, 1);
  EXPECT_EQ(s.pruned, 0);
  EXPECT_EQ(s.after, 4 + 1 + 2 - 1);
  EXPECT_EQ(m.size(), s.after);
  // Order: survivors of the originals (0, 2, 3), the clone of 0, the two children of 1.
  EXPECT_TRUE(torch::equal(m.keyframeIds(), torch::tensor({0, 2, 3, 0, 1, 1}, torch::kInt64)));
  EXPECT_TRUE(torch::equal(m.means()[3], m.means()[0]));  // clone in place
  EXPECT_NEAR(m.opacities()[3].item<double>(), 0.6, 1e-12);  // tpd off: clone inherits opacity
  // Statistics are reset after densification.
  EXPECT_EQ(m.gradAccum().abs().max().item<double>(), 0.0);
  EXPECT_EQ(m.gradAccum().size(0), m.size());
}

TEST(DensityControl, SplitKeepsOpacityAndShrinksScaleBy1_6) {
  GaussianModel m = fourGaussians();
  const torch::Tensor parent_sh = m.shs()[1].detach().clone();
  const torch::Tensor parent_q = m.rawRotations()[1].detach().clone();
  densifyAndPrune(m, nullptr, noPrune(), 1.0, 7);
  for (int c : {4, 5}) {
    EXPECT_NEAR(m.opacities()[c].item<double>(), 0.4, 1e-12);
    EXPECT_TRUE(torch::allclose(m.scales()[c], torch::full({3}, 0.05 / 1.6, kD), 0, 1e-12));  // / (0.8 * 2)
    EXPECT_TRUE(torch::equal(m.shs()[c], parent_sh));
    EXPECT_TRUE(torch::equal(m.rawRotations()[c], parent_q));
  }
  EXPECT_FALSE(torch::equal(m.means()[4], m.means()[5]));  // two distinct samples
}

TEST(DensityControl, SplitChildrenSampleTheParentGaussian) {
  // 1500 copies of one anisotropic, rotated Gaussian, all split: the 3000 children's sample mean
  // and covariance must match N(mu, R S^2 R^T) within sampling error.
  const int n = 1500;
  GaussianModel m(0, torch::kCPU, torch::kFloat64);
  const torch::Tensor mu = torch::tensor({0.5, -0.2, 3.0}, kD);
  const torch::Tensor s = torch::tensor({0.2, 0.05, 0.1}, kD);
  m.add(mu.expand({n, 3}), torch::full({n, 3}, 0.5, kD), s.expand({n, 3}), torch::full({n}, 0.5, kD), 0);
  const torch::Tensor q = torch::tensor({0.9, 0.3, -0.2, 0.25}, kD);
  m.assignRows(kRotations, torch::arange(n), q.expand({n, 4}));
  setGradients(m, torch::full({n}, 1.0, kD));
  const DensifySummary sum = densifyAndPrune(m, nullptr, noPrune(), 1.0, 123);
  ASSERT_EQ(sum.split, n);
  ASSERT_EQ(m.size(), 2 * n);
  const torch::Tensor x = m.means().detach();
  const torch::Tensor mean = x.mean(0);
  const torch::Tensor d = x - mean;
  const torch::Tensor cov = torch::matmul(d.t(), d) / (2 * n - 1);
  const Eigen::Matrix3d R = Eigen::Quaterniond(0.9, 0.3, -0.2, 0.25).normalized().toRotationMatrix();
  const Eigen::Matrix3d S = Eigen::Vector3d(0.2, 0.05, 0.1).asDiagonal();
  const Eigen::Matrix3d Sigma = R * S * S * R.transpose();
  for (int i = 0; i < 3; ++i) {
    // Standard error of the mean: sqrt(Sigma_ii / 3000); allow 5 sigma.
    EXPECT_NEAR(mean[i].item<double>(), mu[i].item<double>(), 5 * std::sqrt(Sigma(i, i) / (2 * n)));
    for (int j = 0; j < 3; ++j) {
      // Standard error of a sample covariance: sqrt((Sigma_ii Sigma_jj + Sigma_ij^2) / n); 5 sigma.
      const double se = std::sqrt((Sigma(i, i) * Sigma(j, j) + Sigma(i, j) * Sigma(i, j)) / (2 * n));
      EXPECT_NEAR(cov[i][j].item<double>(), Sigma(i, j), 5 * se) << i << "," << j;
    }
  }
  // Same seed -> same children.
  GaussianModel m2(0, torch::kCPU, torch::kFloat64);
  m2.add(mu.expand({n, 3}), torch::full({n, 3}, 0.5, kD), s.expand({n, 3}), torch::full({n}, 0.5, kD), 0);
  m2.assignRows(kRotations, torch::arange(n), q.expand({n, 4}));
  setGradients(m2, torch::full({n}, 1.0, kD));
  densifyAndPrune(m2, nullptr, noPrune(), 1.0, 123);
  EXPECT_TRUE(torch::equal(m2.means(), m.means()));
}

TEST(DensityControl, TpdClonePreservesCentrePixelTransmittance) {
  // One Gaussian with opacity a vs the TPD pair (parent + clone, both 1 - sqrt(1 - a)), rendered
  // with the CPU rasterizer: the centre-pixel transmittance 1 - alpha must be the same; without
  // TPD the pair transmits (1 - a)^2 instead.
  const raster::CameraParams cam = test::frontCamera(32, 24);
  const int u = 15, v = 11;
  const double z = 2.0;
  const torch::Tensor centre =
      torch::tensor({(u - double(cam.cx)) * z / double(cam.fx), (v - double(cam.cy)) * z / double(cam.fy), z}, kD).view({1, 3});
  for (double a : {0.3, 0.6, 0.9}) {
    for (bool tpd : {true, false}) {
      GaussianModel m(0, torch::kCPU, torch::kFloat64);
      m.add(centre, torch::full({1, 3}, 0.7, kD), torch::full({1, 3}, 0.004, kD), torch::full({1}, a, kD), 0);
      torch::NoGradGuard ng;
      const double t_before = 1.0 - m.render(cam).alpha[0][v][u].item<double>();
      ASSERT_NEAR(t_before, 1 - a, 1e-6);
      setGradients(m, torch::full({1}, 1.0, kD));
      DensityControlOptions o = noPrune();
      o.tpd = tpd;
      const DensifySummary s = densifyAndPrune(m, nullptr, o, 1.0, 0);
      ASSERT_EQ(s.cloned, 1);
      ASSERT_EQ(m.size(), 2);
      const double a_hat = 1 - std::sqrt(1 - a);
      if (tpd) {
        EXPECT_NEAR(m.opacities()[0].item<double>(), a_hat, 1e-12);
        EXPECT_NEAR(m.opacities()[1].item<double>(), a_hat, 1e-12);
      }
      const double t_after = 1.0 - m.render(cam).alpha[0][v][u].item<double>();
      if (tpd) {
        EXPECT_NEAR(t_after, t_before, 1e-6) << "a = " << a;
      } else {
        EXPECT_NEAR(t_after, (1 - a) * (1 - a), 1e-6) << "a = " << a;
      }
    }
  }
  EXPECT_NEAR(transmittancePreservingOpacity(torch::tensor({0.75}, kD)).item<double>(), 0.5, 1e-15);
}

TEST(DensityControl, TransmittancePreservingLogitIsStableAndMatchesClosedForm) {
  // Moderate logits: equals logit(1 - sqrt(1 - sigmoid(l))) computed naively in double.
  // (|l| <= 15: beyond, the naive double form itself loses digits to cancellation in 1 - a.)
  const torch::Tensor l = torch::linspace(-15.0, 15.0, 61, kD);
  const torch::Tensor a = torch::sigmoid(l);
  const torch::Tensor naive = inverseSigmoid(1.0 - torch::sqrt(1.0 - a));
  EXPECT_LT((transmittancePreservingLogit(l) - naive).abs().max().item<double>(), 1e-7);
  // Saturated float logits: sigmoid rounds to 1 and the naive form is +inf; the stable one is
  // finite and its opacity still satisfies (1 - a_hat)^2 = 1 - a (checked in double).
  const torch::Tensor big = torch::tensor({17.0f, 30.0f, 80.0f, 1000.0f, -80.0f, -200.0f});
  EXPECT_TRUE(std::isinf(inverseSigmoid(1.0 - torch::sqrt(1.0 - torch::sigmoid(big)))[1].item<float>()));
  const torch::Tensor stable = transmittancePreservingLogit(big);
  EXPECT_TRUE(torch::isfinite(stable).all().item<bool>());
  const torch::Tensor bd = big.to(torch::kFloat64).slice(0, 0, 3);
  const torch::Tensor one_minus_hat = torch::sigmoid(-stable.to(torch::kFloat64).slice(0, 0, 3));
  const torch::Tensor one_minus_a = torch::sigmoid(-bd);
  EXPECT_LT(((one_minus_hat * one_minus_hat - one_minus_a) / one_minus_a).abs().max().item<double>(), 1e-4);
}

TEST(DensityControl, OptimizerMomentsOfSurvivorsUnchangedAndNewOnesZero) {
  GaussianModel m = fourGaussians();
  Adam adam = m.makeOptimizer(GaussianLearningRates{}, 1.0);
  torch::manual_seed(5);
  for (int g = 0; g < kNumParamGroups; ++g) {
    torch::Tensor p = m.param(static_cast<ParamGroup>(g));
    p.mutable_grad() = torch::randn_like(p);
  }
  adam.step();
  adam.zeroGrad();
  std::vector<torch::Tensor> m0, v0;
  for (int g = 0; g < kNumParamGroups; ++g) {
    m0.push_back(adam.group(g).exp_avg.clone());
    v0.push_back(adam.group(g).exp_avg_sq.clone());
  }
  DensityControlOptions o = noPrune();
  o.tpd = true;  // the TPD parent keeps its moments (it is the same Gaussian)
  densifyAndPrune(m, &adam, o, 1.0, 3);
  ASSERT_EQ(m.size(), 6);
  const torch::Tensor survivors = torch::tensor({0, 2, 3});
  for (int g = 0; g < kNumParamGroups; ++g) {
    EXPECT_TRUE(torch::equal(adam.group(g).exp_avg.narrow(0, 0, 3), m0[g].index_select(0, survivors))) << g;
    EXPECT_TRUE(torch::equal(adam.group(g).exp_avg_sq.narrow(0, 0, 3), v0[g].index_select(0, survivors))) << g;
    EXPECT_EQ(adam.group(g).exp_avg.narrow(0, 3, 3).abs().max().item<double>(), 0.0) << g;
    EXPECT_EQ(adam.group(g).exp_avg_sq.narrow(0, 3, 3).abs().max().item<double>(), 0.0) << g;
    EXPECT_TRUE(adam.group(g).param.is_same(m.param(static_cast<ParamGroup>(g))));
  }
  // Prune: remove the low-opacity ones and check alignment again.
  m.assignRows(kOpacityLogits, torch::tensor({1, 4}), inverseSigmoid(torch::full({2, 1}, 0.001, kD)));
  std::vector<torch::Tensor> m1;
  for (int g = 0; g < kNumParamGroups; ++g) m1.push_back(adam.group(g).exp_avg.clone());
  DensityControlOptions po = noPrune();
  po.min_opacity = 0.005;
  EXPECT_EQ(prune(m, &adam, po, 1.0), 2);
  const torch::Tensor kept = torch::tensor({0, 2, 3, 5});
  for (int g = 0; g < kNumParamGroups; ++g)
    EXPECT_TRUE(torch::equal(adam.group(g).exp_avg, m1[g].index_select(0, kept))) << g;
}

TEST(DensityControl, PruneMasks) {
  // 0: opacity below min; 1: screen radius too big; 2: world scale too big; 3: fine.
  GaussianModel m(0, torch::kCPU, torch::kFloat64);
  m.add(torch::zeros({4, 3}, kD), torch::full({4, 3}, 0.5, kD),
        torch::tensor({0.01, 0.01, 0.5, 0.01}, kD).view({4, 1}).expand({4, 3}).contiguous(),
        torch::tensor({0.001, 0.5, 0.5, 0.5}, kD), torch::arange(4, torch::kInt64));
  setGradients(m, torch::zeros({4}, kD), torch::tensor({3, 40, 3, 3}, torch::kInt32));
  DensityControlOptions o;
  o.min_opacity = 0.005;
  o.max_screen_size = 20;
  o.max_world_size_factor = 0.1;  // extent 2 -> 0.2
  const double extent = 2.0;
  // A fresh copy of the 4 rows per case (the model is a handle to shared tensors).
  auto run = [&](const DensityControlOptions& opt) {
    GaussianModel x(0, torch::kCPU, torch::kFloat64);
    x.append(m.rows(torch::arange(4)));
    setGradients(x, torch::zeros({4}, kD), torch::tensor({3, 40, 3, 3}, torch::kInt32));
    const DensifySummary s = densifyAndPrune(x, nullptr, opt, extent);
    return std::make_pair(s.pruned, x.keyframeIds().clone());
  };
  auto [n_all, kf_all] = run(o);
  EXPECT_EQ(n_all, 3);
  EXPECT_TRUE(torch::equal(kf_all, torch::tensor({3}, torch::kInt64)));
  DensityControlOptions no_screen = o;
  no_screen.max_screen_size = 0;  // off
  auto [n_ns, kf_ns] = run(no_screen);
  EXPECT_EQ(n_ns, 2);
  EXPECT_TRUE(torch::equal(kf_ns, torch::tensor({1, 3}, torch::kInt64)));
  DensityControlOptions no_world = o;
  no_world.max_world_size_factor = 0;  // off
  auto [n_nw, kf_nw] = run(no_world);
  EXPECT_EQ(n_nw, 2);
  EXPECT_TRUE(torch::equal(kf_nw, torch::tensor({2, 3}, torch::kInt64)));
}

TEST(DensityControl, OneRebuildEqualsDensifyingThenPruningTheDensifiedSet) {
  // densifyAndPrune evaluates the prune test of the densified set on the parents' rows (one host read for
  // every count) and rebuilds the model once. The reference is the order 3DGS runs: densify (clones and
  // children appended, split parents removed), then prune the set that exists then. 600 float Gaussians with
  // clones, splits and prunes in every block: TPD clones below min_opacity with their parents (alpha < ~0.1
  // gives alpha_hat < 0.05), split children whose scale / 1.6 still exceeds the world-size bound, parents
  // whose children survive. Everything must agree exactly: values, order, keyframe ids, Adam moments.
  const int64_t n = 600;
  const auto kF = torch::TensorOptions().dtype(torch::kFloat32);
  torch::manual_seed(41);
  const torch::Tensor means = torch::randn({n, 3}, kF) + torch::tensor({0.f, 0.f, 3.f});
  const torch::Tensor rgb = torch::rand({n, 3}, kF);
  const torch::Tensor scales =
      torch::exp(torch::empty({n, 1}, kF).uniform_(std::log(0.002), std::log(0.3))) * torch::tensor({1.f, 0.8f, 0.6f});
  const torch::Tensor alpha = torch::empty({n}, kF).uniform_(0.01f, 0.99f);
  const torch::Tensor grads = torch::where(torch::rand({n}, kF) < 0.6, torch::full({n}, 1e-3f, kF), torch::full({n}, 1e-5f, kF));
  auto make = [&](GaussianModel& m, Adam& adam) {
    m.add(means, rgb, scales, alpha, torch::arange(n, torch::kInt64));
    adam = m.makeOptimizer(GaussianLearningRates{}, 1.0);
    torch::manual_seed(42);
    for (int g = 0; g < kNumParamGroups; ++g) {
      torch::Tensor p = m.param(static_cast<ParamGroup>(g));
      p.mutable_grad() = torch::randn_like(p);
    }
    adam.step();
    adam.zeroGrad();
    RenderResult r;
    r.means2d = torch::zeros({n, 2}, kF).requires_grad_(true);
    r.means2d.mutable_grad() = torch::stack({grads, torch::zeros_like(grads)}, 1);
    r.visibility = torch::ones({n}, torch::kBool);
    r.radii = torch::full({n}, 3, torch::kInt32);
    m.addDensificationStats(r);
  };
  GaussianModel a(0, torch::kCPU, torch::kFloat32), b(0, torch::kCPU, torch::kFloat32);
  Adam adam_a = a.makeOptimizer(GaussianLearningRates{}, 1.0), adam_b = adam_a;
  make(a, adam_a);
  make(b, adam_b);
  DensityControlOptions o;
  o.tpd = true;
  o.min_opacity = 0.05;
  o.max_screen_size = 0;  // the reference's separate prune sees radii reset by the densification
  o.max_world_size_factor = 0.1;
  const double extent = 1.0;  // clone / split boundary 0.01, world-size bound 0.1
  const DensifySummary s = densifyAndPrune(a, &adam_a, o, extent, 5);
  DensityControlOptions densify_only = o;
  densify_only.min_opacity = 0;
  densify_only.max_world_size_factor = 0;
  const DensifySummary d = densifyAndPrune(b, &adam_b, densify_only, extent, 5);
  const int64_t pruned = prune(b, &adam_b, o, extent);
  EXPECT_EQ(s.cloned, d.cloned);
  EXPECT_EQ(s.split, d.split);
  EXPECT_EQ(s.pruned, pruned);
  EXPECT_EQ(s.after, b.size());
  EXPECT_EQ(s.after, n - s.split + s.cloned + 2 * s.split - s.pruned);
  // Every block is exercised.
  EXPECT_GT(s.cloned, 50);
  EXPECT_GT(s.split, 50);
  EXPECT_GT(s.pruned, 20);
  ASSERT_EQ(d.after, n - s.split + s.cloned + 2 * s.split);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_TRUE(torch::equal(a.keyframeIds(), b.keyframeIds()));
  for (int g = 0; g < kNumParamGroups; ++g) {
    EXPECT_TRUE(torch::equal(a.param(static_cast<ParamGroup>(g)), b.param(static_cast<ParamGroup>(g)))) << g;
    EXPECT_TRUE(torch::equal(adam_a.group(g).exp_avg, adam_b.group(g).exp_avg)) << g;
    EXPECT_TRUE(torch::equal(adam_a.group(g).exp_avg_sq, adam_b.group(g).exp_avg_sq)) << g;
    EXPECT_TRUE(adam_a.group(g).param.is_same(a.param(static_cast<ParamGroup>(g)))) << g;
  }
  // The densification statistics restart from zero at the new size.
  EXPECT_EQ(a.gradAccum().size(0), a.size());
  EXPECT_EQ(a.gradDenom().abs().max().item<float>(), 0.f);
}

TEST(DensityControl, ResetOpacityClampsAndZeroesMoments) {
  GaussianModel m = fourGaussians();
  Adam adam = m.makeOptimizer(GaussianLearningRates{}, 1.0);
  for (int g = 0; g < kNumParamGroups; ++g) {
    torch::Tensor p = m.param(static_cast<ParamGroup>(g));
    p.mutable_grad() = torch::ones_like(p);
  }
  adam.step();
  m.assignRows(kOpacityLogits, torch::tensor({2}), inverseSigmoid(torch::full({1, 1}, 0.003, kD)));
  resetOpacity(m, &adam, 0.01);
  EXPECT_TRUE(torch::allclose(m.opacities().view({-1}), torch::tensor({0.01, 0.01, 0.003, 0.01}, kD), 0, 1e-12));
  EXPECT_EQ(adam.group(kOpacityLogits).exp_avg.abs().max().item<double>(), 0.0);
  EXPECT_GT(adam.group(kMeans).exp_avg.abs().min().item<double>(), 0.0);  // other groups untouched
  EXPECT_TRUE(adam.group(kOpacityLogits).param.is_same(m.opacityLogits()));
}

TEST(DensityControl, OptionsCheckNamesField) {
  DensityControlOptions o;
  EXPECT_NO_THROW(o.Check());
  o.grad_threshold = 0;
  try {
    o.Check();
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("grad_threshold"), std::string::npos) << e.what();
  }
  o = DensityControlOptions{};
  o.split_count = 1;
  EXPECT_THROW(o.Check(), InputError);
  o = DensityControlOptions{};
  o.percent_dense = 0;
  EXPECT_THROW(o.Check(), InputError);
  GaussianModel m = fourGaussians();
  EXPECT_THROW(densifyAndPrune(m, nullptr, DensityControlOptions{}, -1.0), InputError);
  EXPECT_THROW(resetOpacity(m, nullptr, 1.5), InputError);
}

}  // namespace
}  // namespace geogs::mapper
