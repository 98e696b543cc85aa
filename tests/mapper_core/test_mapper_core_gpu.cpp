// GPU (ctest label gpu): the CUDA paths of the mapper core against their CPU counterparts.
//  * the autograd rasterize function on CUDA vs CPU (float): images and every gradient;
//  * the fused CUDA L1 + D-SSIM loss vs the conv2d formulation: value and gradient;
//  * Adam (sparse) and densifyAndPrune on CUDA vs CPU;
//  * the 3D smoothing filter (variance, filtered render and its gradients) on CUDA vs CPU.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "gaussian_mapper/density_control.h"
#include "gaussian_mapper/gaussian_model.h"
#include "gaussian_mapper/losses.h"
#include "gaussian_mapper/rasterize_function.h"
#include "gaussian_mapper/smoothing_filter.h"
#include "test_util.h"

namespace geogs::mapper {
namespace {

double cosine(const torch::Tensor& a, const torch::Tensor& b) {
  const torch::Tensor x = a.to(torch::kCPU, torch::kFloat64).reshape({-1}), y = b.to(torch::kCPU, torch::kFloat64).reshape({-1});
  return (x * y).sum().item<double>() / (x.norm().item<double>() * y.norm().item<double>() + 1e-300);
}

class MapperCoreGpu : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device";
  }
};

TEST_F(MapperCoreGpu, RasterizeFunctionCudaMatchesCpu) {
  const int n = 3000, k = 16, w = 320, h = 240;
  test::Scene s = test::randomScene(n, k, torch::kFloat32, 5, 1.2f);
  const raster::CameraParams cam = test::frontCamera(w, h, 200.0f);
  raster::RasterSettings set;
  set.sh_degree = 3;
  set.sh_coeffs = k;
  torch::manual_seed(6);
  const torch::Tensor wc = torch::randn({3, h, w}), wd = torch::randn({1, h, w}), wa = torch::randn({1, h, w});
  struct Out {
    torch::Tensor color, depth, alpha, radii;
    std::vector<torch::Tensor> grads;
  };
  auto run = [&](torch::Device dev) {
    std::vector<torch::Tensor> in = {s.means, s.scales, s.rotations, s.opacities, s.sh};
    for (auto& t : in) t = t.to(dev).clone().requires_grad_(true);
    const RenderResult r = rasterizeGaussians(in[0], in[1], in[2], in[3], in[4], torch::Tensor(), cam, set);
    ((r.color * wc.to(dev)).sum() + (r.depth * wd.to(dev)).sum() + (r.alpha * wa.to(dev)).sum()).backward();
    Out o{r.color.detach().cpu(), r.depth.detach().cpu(), r.alpha.detach().cpu(), r.radii.cpu(), {}};
    for (auto& t : in) o.grads.push_back(t.grad().cpu());
    o.grads.push_back(r.means2d.grad().cpu());
    return o;
  };
  const Out cpu = run(torch::kCPU), gpu = run(torch::kCUDA);
  EXPECT_LE((cpu.color - gpu.color).abs().max().item<float>(), 1e-4f);
  EXPECT_LE((cpu.alpha - gpu.alpha).abs().max().item<float>(), 1e-4f);
  EXPECT_LE((cpu.depth - gpu.depth).abs().max().item<float>(), 1e-3f);  // depth in metres (z ~ 3)
  EXPECT_TRUE(torch::equal(cpu.radii, gpu.radii));
  const char* names[] = {"means", "scales", "rotations", "opacities", "sh", "means2d"};
  for (size_t i = 0; i < cpu.grads.size(); ++i) {
    EXPECT_GE(cosine(cpu.grads[i], gpu.grads[i]), 0.9999) << names[i];
    const double rel = (cpu.grads[i] - gpu.grads[i]).norm().item<double>() / (cpu.grads[i].norm().item<double>() + 1e-30);
    EXPECT_LE(rel, 1e-3) << names[i];
  }
}

TEST_F(MapperCoreGpu, FusedPhotometricLossMatchesConvFormulation) {
  torch::manual_seed(7);
  const torch::Tensor target = torch::rand({3, 97, 131}, torch::kCUDA);
  torch::Tensor a = torch::rand({3, 97, 131}, torch::kCUDA).requires_grad_(true);
  torch::Tensor b = a.detach().clone().requires_grad_(true);
  PhotometricLossOptions fused, conv;
  conv.fused_cuda = false;
  const torch::Tensor la = photometricLoss(a, target, fused), lb = photometricLoss(b, target, conv);
  la.backward();
  lb.backward();
  EXPECT_NEAR(la.item<float>(), lb.item<float>(), 1e-5f);
  EXPECT_GE(cosine(a.grad(), b.grad()), 0.9999);
  EXPECT_LE((a.grad() - b.grad()).abs().max().item<float>(), 1e-6f);
}

TEST_F(MapperCoreGpu, AdamAndDensityControlMatchCpu) {
  auto build = [](torch::Device dev) {
    torch::manual_seed(8);
    GaussianModel m(3, dev, torch::kFloat32);
    const int n = 500;
    m.add(torch::randn({n, 3}), torch::rand({n, 3}), 0.002 + 0.05 * torch::rand({n, 3}), 0.05 + 0.9 * torch::rand({n}), 3);
    return m;
  };
  GaussianModel mc = build(torch::kCPU), mg = build(torch::kCUDA);
  AdamOptions ao;
  ao.sparse_visibility = true;
  Adam ac = mc.makeOptimizer(GaussianLearningRates{}, 1.0, ao), ag = mg.makeOptimizer(GaussianLearningRates{}, 1.0, ao);
  torch::manual_seed(9);
  const torch::Tensor visible = torch::rand({500}) > 0.3;
  for (int g = 0; g < kNumParamGroups; ++g) {
    torch::Tensor pc = mc.param(static_cast<ParamGroup>(g)), pg = mg.param(static_cast<ParamGroup>(g));
    pc.mutable_grad() = torch::randn_like(pc);
    pg.mutable_grad() = pc.grad().to(torch::kCUDA);
  }
  ac.step(visible);
  ag.step(visible.to(torch::kCUDA));
  for (int g = 0; g < kNumParamGroups; ++g)
    EXPECT_TRUE(torch::allclose(mc.param(static_cast<ParamGroup>(g)), mg.param(static_cast<ParamGroup>(g)).cpu(), 1e-5, 1e-6)) << g;
  // Same statistics -> same densification on both devices (split sampling seeded on the CPU).
  RenderResult r;
  torch::manual_seed(10);
  const torch::Tensor g2 = torch::rand({500, 2}) * 1e-3;
  for (auto* pair : {&mc, &mg}) {
    r.means2d = torch::zeros({500, 2}, torch::TensorOptions().device(pair->device())).requires_grad_(true);
    r.means2d.mutable_grad() = g2.to(pair->device());
    r.visibility = torch::ones({500}, torch::TensorOptions().dtype(torch::kBool).device(pair->device()));
    r.radii = torch::full({500}, 4, torch::TensorOptions().dtype(torch::kInt32).device(pair->device()));
    pair->addDensificationStats(r);
  }
  DensityControlOptions o;
  o.tpd = true;
  const DensifySummary sc = densifyAndPrune(mc, &ac, o, 1.0, 11), sg = densifyAndPrune(mg, &ag, o, 1.0, 11);
  EXPECT_EQ(sc.cloned, sg.cloned);
  EXPECT_EQ(sc.split, sg.split);
  EXPECT_EQ(sc.after, sg.after);
  EXPECT_TRUE(torch::allclose(mc.means(), mg.means().cpu(), 1e-5, 1e-6));
  EXPECT_TRUE(torch::allclose(mc.opacities(), mg.opacities().cpu(), 1e-5, 1e-6));
}

TEST_F(MapperCoreGpu, SmoothingFilterMatchesCpu) {
  // 2000 Gaussians 1.5-4.5 m in front of two views (one 0.5 m to the side, other intrinsics): the
  // filter variance, the filtered render and the gradients through the filter agree across devices.
  PinholeIntrinsics k;
  k.width = 160;
  k.height = 120;
  k.fx = k.fy = 120;
  k.cx = 80;
  k.cy = 60;
  PinholeIntrinsics k2 = k;
  k2.fx = 150;
  k2.fy = 140;
  Eigen::Isometry3d T_side = Eigen::Isometry3d::Identity();
  T_side.translation() = Eigen::Vector3d(-0.5, 0.0, 0.0);
  const std::vector<SmoothingView> views = {{Eigen::Isometry3d::Identity(), k}, {T_side, k2}};
  auto build = [](torch::Device dev) {
    torch::manual_seed(12);
    GaussianModel m(1, dev, torch::kFloat32);
    const int n = 2000;
    const torch::Tensor xy = (torch::rand({n, 2}) - 0.5) * 3.0, z = 1.5 + 3.0 * torch::rand({n, 1});
    m.add(torch::cat({xy, z}, 1), torch::rand({n, 3}), 0.001 + 0.02 * torch::rand({n, 3}), 0.1 + 0.8 * torch::rand({n}), 0);
    return m;
  };
  GaussianModel mc = build(torch::kCPU), mg = build(torch::kCUDA);
  const double c = 0.2, z_near = 0.01;
  const torch::Tensor vc = smoothingFilterVariance(mc.means().detach(), views, c, z_near);
  const torch::Tensor vg = smoothingFilterVariance(mg.means().detach(), views, c, z_near);
  ASSERT_TRUE(vg.is_cuda());
  EXPECT_TRUE(torch::allclose(vc, vg.cpu(), 1e-5, 1e-12));
  // Closed form for the first Gaussian's sharpest-view footprint is in tests/mapper; here: nonzero.
  EXPECT_GT(vc.min().item<double>(), 0.0);
  mc.setSmoothingVariance(vc);
  mg.setSmoothingVariance(vg);
  const raster::CameraParams cam = makeCameraParams(k, Eigen::Isometry3d::Identity());
  torch::manual_seed(13);
  const torch::Tensor w = torch::randn({3, k.height, k.width});
  auto run = [&](GaussianModel& m) {
    const RenderResult r = m.render(cam);
    (r.color * w.to(m.device())).sum().backward();
    return std::vector<torch::Tensor>{r.color.detach().cpu(), m.logScales().grad().cpu(), m.opacityLogits().grad().cpu()};
  };
  const std::vector<torch::Tensor> oc = run(mc), og = run(mg);
  EXPECT_LE((oc[0] - og[0]).abs().max().item<float>(), 1e-4f);
  const char* names[] = {"color", "log_scales", "opacity_logits"};
  for (size_t i = 1; i < oc.size(); ++i) {
    EXPECT_GE(cosine(oc[i], og[i]), 0.9999) << names[i];
    EXPECT_LE((oc[i] - og[i]).norm().item<double>() / (oc[i].norm().item<double>() + 1e-30), 1e-3) << names[i];
  }
  // The filter is active: the same model unfiltered renders differently.
  GaussianModel plain = build(torch::kCUDA);
  torch::NoGradGuard no_grad;
  EXPECT_GT((plain.render(cam).color.cpu() - oc[0]).abs().max().item<float>(), 1e-3f);
}

}  // namespace
}  // namespace geogs::mapper
