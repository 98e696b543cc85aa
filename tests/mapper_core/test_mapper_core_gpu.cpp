// GPU (ctest label gpu): the CUDA paths of the mapper core against their CPU counterparts.
//  * the autograd rasterize function on CUDA vs CPU (float): images and every gradient;
//  * the fused CUDA L1 + D-SSIM loss vs the conv2d formulation: value and gradient;
//  * Adam (sparse) and densifyAndPrune on CUDA vs CPU.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "gaussian_mapper/density_control.h"
#include "gaussian_mapper/gaussian_model.h"
#include "gaussian_mapper/losses.h"
#include "gaussian_mapper/rasterize_function.h"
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

}  // namespace
}  // namespace geogs::mapper
