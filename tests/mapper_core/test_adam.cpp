// Adam: closed-form first step, equality with torch::optim::Adam over several steps, sparse
// (visibility-masked) semantics, row edits keep the moments aligned, option checks.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "core/error.h"
#include "gaussian_mapper/adam.h"

namespace geogs::mapper {
namespace {

const auto kD = torch::TensorOptions().dtype(torch::kFloat64);

TEST(Adam, FirstStepMatchesClosedForm) {
  // After one step m_hat = g and v_hat = g^2 exactly, so p1 = p0 - lr g / (|g| + eps).
  torch::manual_seed(1);
  torch::Tensor p = torch::randn({5, 3}, kD).requires_grad_(true);
  const torch::Tensor p0 = p.detach().clone();
  const torch::Tensor g = torch::randn({5, 3}, kD);
  AdamOptions o;
  o.eps = 1e-8;
  Adam adam(o);
  const double lr = 0.01;
  adam.addGroup("p", p, lr);
  p.mutable_grad() = g.clone();
  adam.step();
  const torch::Tensor expected = p0 - lr * g / (g.abs() + o.eps);
  EXPECT_TRUE(torch::allclose(p.detach(), expected, 1e-14, 1e-15));
  EXPECT_EQ(adam.group(0).step, 1);
  EXPECT_TRUE(torch::allclose(adam.group(0).exp_avg, 0.1 * g, 1e-12, 0));
  EXPECT_TRUE(torch::allclose(adam.group(0).exp_avg_sq, 0.001 * g * g, 1e-12, 0));
}

TEST(Adam, MatchesTorchOptimAdamOverSeveralSteps) {
  torch::manual_seed(2);
  const torch::Tensor init = torch::randn({7, 4}, kD);
  const torch::Tensor target = torch::randn({7, 4}, kD);
  torch::Tensor a = init.clone().requires_grad_(true);
  torch::Tensor b = init.clone().requires_grad_(true);
  const double lr = 0.05, eps = 1e-15;
  AdamOptions o;
  o.eps = eps;
  Adam ours(o);
  ours.addGroup("a", a, lr);
  torch::optim::Adam ref({b}, torch::optim::AdamOptions(lr).betas({0.9, 0.999}).eps(eps));
  for (int it = 0; it < 6; ++it) {
    // A non-quadratic loss so the gradients change direction and magnitude between steps.
    ours.zeroGrad();
    ((a - target).pow(4).sum() + a.sin().sum()).backward();
    ours.step();
    ref.zero_grad();
    ((b - target).pow(4).sum() + b.sin().sum()).backward();
    ref.step();
  }
  EXPECT_TRUE(torch::allclose(a.detach(), b.detach(), 1e-12, 1e-14)) << (a - b).abs().max().item<double>();
}

TEST(Adam, SparseVisibilityUpdatesOnlyVisibleRows) {
  torch::manual_seed(3);
  const torch::Tensor init = torch::randn({6, 3}, kD);
  const torch::Tensor g1 = torch::randn({6, 3}, kD), g2 = torch::randn({6, 3}, kD);
  const torch::Tensor visible = torch::tensor({true, false, true, true, false, true});
  AdamOptions so;
  so.sparse_visibility = true;
  torch::Tensor ps = init.clone().requires_grad_(true);
  Adam sparse(so);
  sparse.addGroup("p", ps, 0.1);
  // Dense Adam on the visible rows alone is the reference for those rows.
  const torch::Tensor vis_idx = torch::nonzero(visible).view({-1});
  torch::Tensor pd = init.index_select(0, vis_idx).clone().requires_grad_(true);
  Adam dense(AdamOptions{});
  dense.addGroup("p", pd, 0.1);
  for (const torch::Tensor& g : {g1, g2}) {
    ps.mutable_grad() = g.clone();
    sparse.step(visible);
    pd.mutable_grad() = g.index_select(0, vis_idx).clone();
    dense.step();
  }
  EXPECT_TRUE(torch::allclose(ps.detach().index_select(0, vis_idx), pd.detach(), 1e-14, 1e-15));
  const torch::Tensor hidden = torch::nonzero(torch::logical_not(visible)).view({-1});
  EXPECT_TRUE(torch::equal(ps.detach().index_select(0, hidden), init.index_select(0, hidden)));
  EXPECT_TRUE(torch::equal(sparse.group(0).exp_avg.index_select(0, hidden), torch::zeros({2, 3}, kD)));
  // With sparse_visibility off the mask is ignored: all rows move.
  torch::Tensor pa = init.clone().requires_grad_(true);
  Adam all(AdamOptions{});
  all.addGroup("p", pa, 0.1);
  pa.mutable_grad() = g1.clone();
  all.step(visible);
  EXPECT_TRUE((pa.detach() != init).all().item<bool>());
  // A mask of the wrong length is an InputError naming the group.
  ps.mutable_grad() = g1.clone();
  EXPECT_THROW(sparse.step(torch::ones({5}, torch::kBool)), InputError);
}

TEST(Adam, RowEditsKeepMomentsAligned) {
  torch::manual_seed(4);
  torch::Tensor p = torch::randn({4, 2}, kD).requires_grad_(true);
  Adam adam(AdamOptions{});
  adam.addGroup("p", p, 0.1);
  p.mutable_grad() = torch::randn({4, 2}, kD);
  adam.step();
  const torch::Tensor m0 = adam.group(0).exp_avg.clone(), v0 = adam.group(0).exp_avg_sq.clone();
  // Append 3 rows: old moments unchanged, new ones zero.
  torch::Tensor p2 = torch::cat({p.detach(), torch::randn({3, 2}, kD)}).requires_grad_(true);
  adam.appendRows(0, p2);
  EXPECT_TRUE(torch::equal(adam.group(0).exp_avg.narrow(0, 0, 4), m0));
  EXPECT_TRUE(torch::equal(adam.group(0).exp_avg_sq.narrow(0, 0, 4), v0));
  EXPECT_TRUE(torch::equal(adam.group(0).exp_avg.narrow(0, 4, 3), torch::zeros({3, 2}, kD)));
  // Keep rows 0, 2, 4.
  const torch::Tensor keep = torch::tensor({true, false, true, false, true, false, false});
  torch::Tensor p3 = p2.detach().index({keep}).requires_grad_(true);
  adam.keepRows(0, keep, p3);
  EXPECT_TRUE(torch::equal(adam.group(0).exp_avg.narrow(0, 0, 1), m0.narrow(0, 0, 1)));
  EXPECT_TRUE(torch::equal(adam.group(0).exp_avg.narrow(0, 1, 1), m0.narrow(0, 2, 1)));
  EXPECT_TRUE(torch::equal(adam.group(0).exp_avg.narrow(0, 2, 1), torch::zeros({1, 2}, kD)));
  EXPECT_TRUE(adam.group(0).param.is_same(p3));
  // Shape mismatches are InputErrors.
  EXPECT_THROW(adam.appendRows(0, torch::zeros({2, 2}, kD)), InputError);
  EXPECT_THROW(adam.appendRows(0, torch::zeros({5, 3}, kD)), InputError);
  EXPECT_THROW(adam.keepRows(0, torch::ones({4}, torch::kBool), p3), InputError);
  EXPECT_THROW(adam.rebind(0, torch::zeros({4, 2}, kD)), InputError);
}

TEST(Adam, SkipsGroupsWithoutGradient) {
  torch::Tensor a = torch::ones({2}, kD).requires_grad_(true), b = torch::ones({2}, kD).requires_grad_(true);
  Adam adam(AdamOptions{});
  adam.addGroup("a", a, 0.1);
  adam.addGroup("b", b, 0.1);
  a.mutable_grad() = torch::ones({2}, kD);
  adam.step();
  EXPECT_EQ(adam.group(0).step, 1);
  EXPECT_EQ(adam.group(1).step, 0);
  EXPECT_TRUE(torch::equal(b.detach(), torch::ones({2}, kD)));
  EXPECT_EQ(adam.groupIndex("b"), 1);
  EXPECT_THROW(adam.groupIndex("c"), InputError);
  EXPECT_THROW(adam.addGroup("a", a, 0.1), InputError);
}

TEST(Adam, OptionsCheckNamesField) {
  AdamOptions o;
  o.beta1 = 1.0;
  try {
    o.Check();
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("beta1"), std::string::npos) << e.what();
  }
  o = AdamOptions{};
  o.eps = 0.0;
  EXPECT_THROW(o.Check(), InputError);
  o = AdamOptions{};
  o.beta2 = std::nan("");
  EXPECT_THROW(o.Check(), InputError);
  EXPECT_THROW(Adam(AdamOptions{}).addGroup("x", torch::zeros({2}), -1.0), InputError);
}

}  // namespace
}  // namespace geogs::mapper
