// GaussianModel: activations, add() conversions, structural edits keep Adam aligned, keyframe
// bookkeeping, densification statistics, rigid transforms, learning-rate schedule.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "core/error.h"
#include "gaussian_mapper/gaussian_model.h"

namespace geogs::mapper {
namespace {

const auto kD = torch::TensorOptions().dtype(torch::kFloat64);

GaussianModel randomModel(int n, uint64_t seed) {
  torch::manual_seed(seed);
  GaussianModel m(3, torch::kCPU, torch::kFloat64);
  m.add(torch::randn({n, 3}, kD), torch::rand({n, 3}, kD), 0.01 + torch::rand({n, 3}, kD) * 0.1,
        0.05 + 0.9 * torch::rand({n}, kD), torch::arange(n, torch::kInt64));
  return m;
}

// Gives every parameter a random gradient and runs one Adam step so all moments are non-zero.
void randomStep(GaussianModel& m, Adam& adam, uint64_t seed) {
  torch::manual_seed(seed);
  for (int g = 0; g < kNumParamGroups; ++g) {
    torch::Tensor p = m.param(static_cast<ParamGroup>(g));
    p.mutable_grad() = torch::randn_like(p);
  }
  adam.step();
}

TEST(GaussianModel, AddConvertsActivatedValues) {
  GaussianModel m(3, torch::kCPU, torch::kFloat64);
  const torch::Tensor means = torch::tensor({1.0, 2.0, 3.0, -1.0, 0.5, 4.0}, kD).view({2, 3});
  const torch::Tensor rgb = torch::tensor({0.0, 0.5, 1.0, 0.25, 0.75, 0.1}, kD).view({2, 3});
  const torch::Tensor scales = torch::tensor({0.1, 0.2, 0.3, 0.01, 0.02, 0.03}, kD).view({2, 3});
  const torch::Tensor op = torch::tensor({0.1, 0.9}, kD);
  m.add(means, rgb, scales, op, 7);
  ASSERT_EQ(m.size(), 2);
  // f_dc = (rgb - 0.5) / C0 so that the degree-0 colour C0 f_dc + 0.5 is the input rgb.
  EXPECT_NEAR(m.featuresDc()[0][0][2].item<double>(), 0.5 / 0.28209479177387814, 1e-12);
  EXPECT_TRUE(torch::allclose(shToRgb(m.featuresDc().squeeze(1)), rgb, 0, 1e-12));
  EXPECT_EQ(m.featuresRest().sizes(), (std::vector<int64_t>{2, 15, 3}));
  EXPECT_EQ(m.featuresRest().abs().max().item<double>(), 0.0);
  EXPECT_TRUE(torch::allclose(m.scales(), scales, 0, 1e-12));
  EXPECT_TRUE(torch::allclose(m.logScales(), scales.log(), 0, 1e-12));
  EXPECT_TRUE(torch::allclose(m.opacities().view({-1}), op, 0, 1e-12));
  EXPECT_TRUE(torch::equal(m.rotations(), torch::tensor({1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0}, kD).view({2, 4})));
  EXPECT_TRUE(torch::equal(m.keyframeIds(), torch::tensor({7, 7}, torch::kInt64)));
  EXPECT_EQ(m.shs().sizes(), (std::vector<int64_t>{2, 16, 3}));
  EXPECT_TRUE(m.means().requires_grad());
  EXPECT_TRUE(m.means().is_leaf());
}

TEST(GaussianModel, RotationsAreNormalisedQuaternions) {
  GaussianModel m = randomModel(5, 1);
  m.assignRows(kRotations, torch::arange(5), torch::randn({5, 4}, kD) * 3);
  EXPECT_TRUE(torch::allclose(m.rotations().norm(2, {1}), torch::ones({5}, kD), 0, 1e-12));
}

TEST(GaussianModel, ShDegree) {
  GaussianModel m(2);
  EXPECT_EQ(m.shCoeffs(), 9);
  EXPECT_EQ(m.activeShDegree(), 0);
  m.oneUpShDegree();
  m.oneUpShDegree();
  m.oneUpShDegree();
  EXPECT_EQ(m.activeShDegree(), 2);  // capped at max
  EXPECT_THROW(m.setActiveShDegree(3), InputError);
  EXPECT_THROW(GaussianModel(4), InputError);
}

TEST(GaussianModel, AddRejectsBadInput) {
  GaussianModel m;
  const torch::Tensor ok3 = torch::rand({4, 3}) + 0.1;
  auto message = [&](const std::function<void()>& f) -> std::string {
    try {
      f();
    } catch (const InputError& e) {
      return e.what();
    }
    return "<no InputError>";
  };
  EXPECT_NE(message([&] { m.add(ok3, torch::rand({3, 3}), ok3, torch::full({4}, 0.5), 0); }).find("rgb"), std::string::npos);
  EXPECT_NE(message([&] { m.add(ok3, ok3, -ok3, torch::full({4}, 0.5), 0); }).find("scales"), std::string::npos);
  EXPECT_NE(message([&] { m.add(ok3, ok3, ok3, torch::full({4}, 1.0), 0); }).find("opacities"), std::string::npos);
  torch::Tensor nan_means = ok3.clone();
  nan_means[2][1] = std::nan("");
  EXPECT_NE(message([&] { m.add(nan_means, ok3, ok3, torch::full({4}, 0.5), 0); }).find("means"), std::string::npos);
  EXPECT_NE(message([&] { m.add(ok3, ok3, ok3, torch::full({4}, 0.5), torch::zeros({3}, torch::kInt64)); }).find("keyframe_ids"),
            std::string::npos);
  EXPECT_EQ(m.size(), 0);
}

TEST(GaussianModel, AddAndRemoveKeepOptimizerMomentsAligned) {
  GaussianModel m = randomModel(6, 2);
  Adam adam = m.makeOptimizer(GaussianLearningRates{}, 2.0);
  randomStep(m, adam, 3);
  std::vector<torch::Tensor> m0, v0;
  for (int g = 0; g < kNumParamGroups; ++g) {
    m0.push_back(adam.group(g).exp_avg.clone());
    v0.push_back(adam.group(g).exp_avg_sq.clone());
    EXPECT_GT(m0.back().abs().min().item<double>(), 0.0);
  }
  // Add 3: old moments unchanged, new rows zero, optimizer bound to the model's new tensors.
  m.add(torch::randn({3, 3}, kD), torch::rand({3, 3}, kD), torch::full({3, 3}, 0.05, kD), torch::full({3}, 0.1, kD), 9, &adam);
  ASSERT_EQ(m.size(), 9);
  for (int g = 0; g < kNumParamGroups; ++g) {
    EXPECT_TRUE(torch::equal(adam.group(g).exp_avg.narrow(0, 0, 6), m0[g]));
    EXPECT_TRUE(torch::equal(adam.group(g).exp_avg_sq.narrow(0, 0, 6), v0[g]));
    EXPECT_EQ(adam.group(g).exp_avg.narrow(0, 6, 3).abs().max().item<double>(), 0.0);
    EXPECT_TRUE(adam.group(g).param.is_same(m.param(static_cast<ParamGroup>(g))));
  }
  // Remove rows 1 and 4 (old) and 7 (new).
  torch::Tensor rm = torch::zeros({9}, torch::kBool);
  rm[1] = true;
  rm[4] = true;
  rm[7] = true;
  const torch::Tensor kf_before = m.keyframeIds().clone();
  m.remove(rm, &adam);
  ASSERT_EQ(m.size(), 6);
  const torch::Tensor old_kept = torch::tensor({0, 2, 3, 5});
  for (int g = 0; g < kNumParamGroups; ++g) {
    EXPECT_TRUE(torch::equal(adam.group(g).exp_avg.narrow(0, 0, 4), m0[g].index_select(0, old_kept)));
    EXPECT_TRUE(torch::equal(adam.group(g).exp_avg_sq.narrow(0, 0, 4), v0[g].index_select(0, old_kept)));
    EXPECT_EQ(adam.group(g).exp_avg.narrow(0, 4, 2).abs().max().item<double>(), 0.0);
    EXPECT_TRUE(adam.group(g).param.is_same(m.param(static_cast<ParamGroup>(g))));
  }
  EXPECT_TRUE(torch::equal(m.keyframeIds(), torch::tensor({0, 2, 3, 5, 9, 9}, torch::kInt64)));
  // The optimizer keeps working on the edited tensors.
  randomStep(m, adam, 4);
  EXPECT_EQ(adam.group(0).step, 2);
  // An optimizer of another model is rejected.
  GaussianModel other = randomModel(2, 5);
  EXPECT_THROW(other.remove(torch::zeros({2}, torch::kBool), &adam), InputError);
}

TEST(GaussianModel, RowsAndAppendRoundTrip) {
  GaussianModel m = randomModel(5, 6);
  const GaussianTensors r = m.rows(torch::tensor({3, 1}));
  m.append(r);
  ASSERT_EQ(m.size(), 7);
  EXPECT_TRUE(torch::equal(m.means()[5], m.means()[3]));
  EXPECT_TRUE(torch::equal(m.featuresRest()[6], m.featuresRest()[1]));
  EXPECT_EQ(m.keyframeIds()[6].item<int64_t>(), 1);
  const GaussianTensors by_mask = m.rows(m.keyframeIds() == 3);
  EXPECT_EQ(by_mask.size(), 2);
}

TEST(GaussianModel, DensificationStatsAccumulateVisibleGradientNorms) {
  GaussianModel m = randomModel(3, 7);
  RenderResult r;
  r.means2d = torch::zeros({3, 2}, kD).requires_grad_(true);
  r.means2d.mutable_grad() = torch::tensor({3.0, 4.0, 1.0, 0.0, 6.0, 8.0}, kD).view({3, 2});
  r.visibility = torch::tensor({true, true, false});
  r.radii = torch::tensor({5, 2, 0}, torch::kInt32);
  m.addDensificationStats(r);
  r.radii = torch::tensor({3, 4, 0}, torch::kInt32);
  m.addDensificationStats(r);
  EXPECT_TRUE(torch::allclose(m.gradAccum().view({-1}), torch::tensor({10.0, 2.0, 0.0}, kD)));
  EXPECT_TRUE(torch::allclose(m.gradDenom().view({-1}), torch::tensor({2.0, 2.0, 0.0}, kD)));
  EXPECT_TRUE(torch::allclose(m.maxRadii2D(), torch::tensor({5.0, 4.0, 0.0}, kD)));
  RenderResult no_grad;
  no_grad.means2d = torch::zeros({3, 2});
  EXPECT_THROW(m.addDensificationStats(no_grad), InputError);
  m.resetDensificationStats();
  EXPECT_EQ(m.gradAccum().abs().max().item<double>(), 0.0);
}

TEST(GaussianModel, TransformGaussiansMovesMeansAndCovariances) {
  GaussianModel m = randomModel(4, 8);
  m.assignRows(kRotations, torch::arange(4), torch::randn({4, 4}, kD));
  const torch::Tensor means0 = m.means().detach().clone();
  const torch::Tensor q0 = m.rotations().detach().clone();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.3, -1.0, 2.0);
  torch::Tensor mask = torch::tensor({true, false, true, false});
  m.transformGaussians(mask, T);
  auto rot = [](const torch::Tensor& q) {
    Eigen::Quaterniond e(q[0].item<double>(), q[1].item<double>(), q[2].item<double>(), q[3].item<double>());
    return e.normalized().toRotationMatrix();
  };
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector3d p(means0[i][0].item<double>(), means0[i][1].item<double>(), means0[i][2].item<double>());
    const Eigen::Vector3d expected = mask[i].item<bool>() ? Eigen::Vector3d(T * p) : p;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(m.means()[i][k].item<double>(), expected[k], 1e-12);
    // The Gaussian's frame (covariance axes) rotates with T: R_new = R_T R_old.
    const Eigen::Matrix3d expected_R = mask[i].item<bool>() ? Eigen::Matrix3d(T.linear() * rot(q0[i])) : rot(q0[i]);
    EXPECT_TRUE(rot(m.rotations()[i]).isApprox(expected_R, 1e-12)) << i;
  }
}

TEST(GaussianModel, ClearEmptiesModelAndOptimizer) {
  GaussianModel m = randomModel(4, 10);
  Adam adam = m.makeOptimizer(GaussianLearningRates{}, 1.0);
  randomStep(m, adam, 11);
  m.clear(&adam);
  EXPECT_EQ(m.size(), 0);
  EXPECT_EQ(m.keyframeIds().numel(), 0);
  EXPECT_EQ(m.gradAccum().size(0), 0);
  for (int g = 0; g < kNumParamGroups; ++g) {
    EXPECT_EQ(adam.group(g).exp_avg.size(0), 0);
    EXPECT_TRUE(adam.group(g).param.is_same(m.param(static_cast<ParamGroup>(g))));
  }
  // The same optimizer keeps serving the refilled model.
  m.add(torch::randn({2, 3}, kD), torch::rand({2, 3}, kD), torch::full({2, 3}, 0.1, kD), torch::full({2}, 0.5, kD), 1, &adam);
  randomStep(m, adam, 12);
  EXPECT_EQ(adam.group(kMeans).exp_avg.size(0), 2);
  EXPECT_GT(adam.group(kMeans).exp_avg.abs().min().item<double>(), 0.0);
}

TEST(GaussianModel, LearningRatesFollow3dgsSchedule) {
  GaussianLearningRates lr;
  const double extent = 2.5;
  EXPECT_NEAR(positionLearningRate(lr, 0, extent), 1.6e-4 * extent, 1e-15);
  EXPECT_NEAR(positionLearningRate(lr, 30000, extent), 1.6e-6 * extent, 1e-15);
  EXPECT_NEAR(positionLearningRate(lr, 99999, extent), 1.6e-6 * extent, 1e-15);
  EXPECT_NEAR(positionLearningRate(lr, 15000, extent), std::sqrt(1.6e-4 * 1.6e-6) * extent, 1e-15);  // geometric mean
  GaussianModel m = randomModel(2, 9);
  Adam adam = m.makeOptimizer(lr, extent);
  EXPECT_EQ(adam.numGroups(), 6);
  EXPECT_EQ(adam.group(kFeaturesRest).name, "f_rest");
  EXPECT_NEAR(adam.learningRate(kFeaturesRest), 2.5e-3 / 20, 1e-18);
  EXPECT_NEAR(adam.learningRate(kOpacityLogits), 0.05, 1e-18);
  EXPECT_NEAR(adam.learningRate(kLogScales), 5e-3, 1e-18);
  EXPECT_NEAR(adam.learningRate(kRotations), 1e-3, 1e-18);
  GaussianModel::updateLearningRate(adam, lr, 30000, extent);
  EXPECT_NEAR(adam.learningRate(kMeans), 1.6e-6 * extent, 1e-15);
  lr.position_lr_final = 1.0;  // > init
  EXPECT_THROW(lr.Check(), InputError);
  EXPECT_THROW(m.makeOptimizer(GaussianLearningRates{}, 0.0), InputError);
}

}  // namespace
}  // namespace geogs::mapper
