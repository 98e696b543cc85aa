// GPU (ctest label gpu): the CUDA paths of the mapper core against their CPU counterparts.
//  * the autograd rasterize function on CUDA vs CPU (float): images and every gradient;
//  * the fused CUDA L1 + D-SSIM loss vs the conv2d formulation: value and gradient;
//  * the raw-parameter render (activations inside the kernels) vs the CPU oracle behind torch's activations;
//  * Adam (sparse) and densifyAndPrune on CUDA vs CPU; the fused multi-group Adam (dense and sparse, several
//    steps) vs the torch-op Adam on CUDA and CPU; the fused density statistics vs the torch ops;
//  * the 3D smoothing filter (variance, filtered render and its gradients) on CUDA vs CPU;
//  * the CUDA k-NN of seeding and the ED footprint vs the host grid search (bit for bit), and the seeding
//    functions built on it (knnScales, setFootprintSpacing) on CUDA vs CPU.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <random>

#include "gaussian_mapper/density_control.h"
#include "gaussian_mapper/gaussian_model.h"
#include "gaussian_mapper/initialization.h"
#include "gaussian_mapper/losses.h"
#include "gaussian_mapper/rasterize_function.h"
#include "gaussian_mapper/smoothing_filter.h"
#include "test_util.h"
#include "tests/support/intrinsics.h"

namespace geogs::mapper {
namespace {

double cosine(const torch::Tensor& a, const torch::Tensor& b) {
  const torch::Tensor x = a.to(torch::kCPU, torch::kFloat64).reshape({-1}), y = b.to(torch::kCPU, torch::kFloat64).reshape({-1});
  return (x * y).sum().item<double>() / (x.norm().item<double>() * y.norm().item<double>() + 1e-300);
}

// |got - ref| / |ref| over all entries, in double on the host.
double relativeError(const torch::Tensor& ref, const torch::Tensor& got) {
  const torch::Tensor r = ref.to(torch::kCPU, torch::kFloat64), g = got.to(torch::kCPU, torch::kFloat64);
  return (r - g).norm().item<double>() / (r.norm().item<double>() + 1e-30);
}

// A scene's Gaussians as the model stores them: means, log-scales, raw quaternions, opacity logits, SH DC
// rows (N,1,3) and the other K - 1 rows (N,K-1,3).
std::vector<torch::Tensor> rawTensorsOf(const test::Scene& s, int k) {
  return {s.means, torch::log(s.scales), s.rotations, torch::log(s.opacities) - torch::log1p(-s.opacities),
          s.sh.narrow(1, 0, 1), s.sh.narrow(1, 1, k - 1)};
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
    EXPECT_LE(relativeError(cpu.grads[i], gpu.grads[i]), 1e-3) << names[i];
  }
}

TEST_F(MapperCoreGpu, RawParameterRenderMatchesCpuThroughTorchActivations) {
  // The kernels activate log-scales / logits and read SH from the DC + rest tensors; the reference is the
  // CPU rasterizer fed exp / sigmoid / cat by torch, whose autograd applies the chain rule. K = 16 (SH 3)
  // and K = 1 (no rest rows: the null sh_rest path).
  for (const int k : {16, 1}) {
    const int n = 3000, w = 320, h = 240;
    test::Scene s = test::randomScene(n, k, torch::kFloat32, 21, 1.2f);
    const raster::CameraParams cam = test::frontCamera(w, h, 200.0f);
    raster::RasterSettings set;
    set.sh_degree = k == 16 ? 3 : 0;
    torch::manual_seed(22);
    const torch::Tensor wc = torch::randn({3, h, w}), wd = torch::randn({1, h, w}), wa = torch::randn({1, h, w});
    const std::vector<torch::Tensor> raw0 = rawTensorsOf(s, k);
    auto leaves = [&](torch::Device dev) {
      std::vector<torch::Tensor> v;
      for (const auto& t : raw0) v.push_back(t.to(dev).contiguous().clone().requires_grad_(true));
      return v;
    };
    auto weighted = [&](const RenderResult& r, torch::Device dev) {
      return (r.color * wc.to(dev)).sum() + (r.depth * wd.to(dev)).sum() + (r.alpha * wa.to(dev)).sum();
    };
    std::vector<torch::Tensor> c = leaves(torch::kCPU), g = leaves(torch::kCUDA);
    raster::RasterSettings cpu_set = set;
    cpu_set.sh_coeffs = k;
    const RenderResult rc = rasterizeGaussians(c[0], torch::exp(c[1]), c[2], torch::sigmoid(c[3]), torch::cat({c[4], c[5]}, 1),
                                               torch::Tensor(), cam, cpu_set);
    const RenderResult rg = rasterizeRawGaussians(g[0], g[1], g[2], g[3], g[4], g[5], torch::Tensor(), cam, set);
    weighted(rc, torch::kCPU).backward();
    weighted(rg, torch::kCUDA).backward();
    EXPECT_LE((rc.color - rg.color.cpu()).abs().max().item<float>(), 1e-4f) << k;
    EXPECT_LE((rc.alpha - rg.alpha.cpu()).abs().max().item<float>(), 1e-4f) << k;
    EXPECT_LE((rc.depth - rg.depth.cpu()).abs().max().item<float>(), 1e-3f) << k;
    EXPECT_TRUE(torch::equal(rc.radii, rg.radii.cpu())) << k;
    EXPECT_GT(rg.visibility.sum().item<int64_t>(), n / 4) << k;  // the scene is really rendered
    const char* names[] = {"means", "log_scales", "rotations", "opacity_logits", "features_dc", "features_rest"};
    for (size_t i = 0; i < c.size(); ++i) {
      if (c[i].numel() == 0) {
        EXPECT_EQ(g[i].grad().numel(), 0) << names[i];
        continue;
      }
      ASSERT_TRUE(g[i].grad().defined()) << names[i];
      EXPECT_GE(cosine(c[i].grad(), g[i].grad()), 0.9999) << names[i] << " K=" << k;
      EXPECT_LE(relativeError(c[i].grad(), g[i].grad()), 1e-3) << names[i] << " K=" << k;
    }
    EXPECT_GE(cosine(rc.means2d.grad(), rg.means2d.grad()), 0.9999) << "means2d K=" << k;
  }
}

/// One case of the raw-pass tests: a random scene's Gaussians (3000, SH degree 3) as raw CUDA leaves that require
/// gradients, rendered once through autograd at 320x240, with a random target image and a mask that drops about a
/// tenth of the pixels (drawn after torch::manual_seed(draw_seed), in that order).
struct RawPassCase {
  int n = 3000, k = 16, w = 320, h = 240;
  test::Scene scene;
  raster::CameraParams cam;
  raster::RasterSettings set;
  torch::Tensor target, mask;
  std::vector<torch::Tensor> raw;
  RenderResult r;
};

RawPassCase rawPassCase(int scene_seed, int draw_seed) {
  RawPassCase c;
  c.scene = test::randomScene(c.n, c.k, torch::kFloat32, scene_seed, 1.2f);
  c.cam = test::frontCamera(c.w, c.h, 200.0f);
  c.set.sh_degree = 3;
  torch::manual_seed(draw_seed);
  c.target = torch::rand({3, c.h, c.w}, torch::kCUDA);
  c.mask = (torch::rand({1, c.h, c.w}, torch::kCUDA) > 0.1).to(torch::kFloat32);
  c.raw = rawTensorsOf(c.scene, c.k);
  for (auto& t : c.raw) t = t.cuda().contiguous().requires_grad_(true);
  c.r = rasterizeRawGaussians(c.raw[0], c.raw[1], c.raw[2], c.raw[3], c.raw[4], c.raw[5], torch::Tensor(), c.cam, c.set);
  return c;
}

/// RawRenderPass::backward's gradients `g` (the six raw parameters, then means2d) against the ones autograd left on
/// `raw` and `r.means2d` for the same loss: the backward kernels accumulate with atomics, so not bit for bit.
void expectAutogradGradients(const std::vector<torch::Tensor>& raw, const RenderResult& r,
                             const std::array<torch::Tensor, 7>& g) {
  const char* names[] = {"means", "log_scales", "rotations", "opacity_logits", "features_dc", "features_rest", "means2d"};
  for (size_t i = 0; i < 7; ++i) {
    const torch::Tensor ref = i < 6 ? raw[i].grad() : r.means2d.grad();
    ASSERT_TRUE(ref.defined()) << names[i];
    EXPECT_GE(cosine(ref, g[i]), 0.99999) << names[i];
    EXPECT_LE(relativeError(ref, g[i]), 1e-5) << names[i];
  }
}

TEST_F(MapperCoreGpu, RenderPassWithoutAutogradGivesTheAutogradGradients) {
  // The mapper's CUDA step (RawRenderPass + the fused loss's own gradient, masked) against the same render
  // and loss through autograd: loss value, every raw-parameter gradient and dL/dmeans2d agree (the backward
  // kernels accumulate with atomics, so not bit for bit).
  const RawPassCase c = rawPassCase(25, 26);
  const int n = c.n, w = c.w, h = c.h;
  const test::Scene& s = c.scene;
  const raster::CameraParams& cam = c.cam;
  const raster::RasterSettings& set = c.set;
  const torch::Tensor &target = c.target, &mask = c.mask;
  const std::vector<torch::Tensor>& raw = c.raw;
  const RenderResult& r = c.r;
  const torch::Tensor loss = photometricLoss(r.color * mask, target);
  loss.backward();

  const RawRenderPass pass({raw[0], raw[1], raw[2], raw[3], raw[4], raw[5]}, cam, set);
  EXPECT_TRUE(torch::equal(pass.radii, r.radii));
  EXPECT_LE((pass.color - r.color).abs().max().item<float>(), 0.f);  // same forward kernels, no atomics
  const auto [value, d_rendered] = photometricLossAndGradient(pass.color * mask, target);
  ASSERT_TRUE(value.defined());
  EXPECT_NEAR(value.item<float>(), loss.item<float>(), 1e-7f);
  expectAutogradGradients(raw, r, pass.backward(d_rendered * mask));
  // And the model-level entry: renderPass + setGradients put them on the model's own leaves.
  GaussianModel m(3, torch::kCUDA, torch::kFloat32);
  m.add(s.means, torch::rand({n, 3}), s.scales, s.opacities.view({-1}), 3);
  m.setActiveShDegree(3);
  ASSERT_TRUE(m.trainsWithoutAutograd());
  const RawRenderPass mp = m.renderPass(cam, {0, 0, 0});
  m.setGradients(mp.backward(torch::ones({3, h, w}, torch::kCUDA)));
  for (int gi = 0; gi < kNumParamGroups; ++gi) EXPECT_TRUE(m.param(static_cast<ParamGroup>(gi)).grad().defined()) << gi;
}

TEST_F(MapperCoreGpu, RenderPassDepthTermGivesTheAutogradGradients) {
  // The mapper's CUDA step with the depth term (optimization.depth_l1_weight): the photometric gradient and
  // depthL1LossAndGradient's own gradient through RawRenderPass::backward, against the same loss by autograd.
  const RawPassCase c = rawPassCase(27, 28);
  const int w = c.w, h = c.h;
  const torch::Tensor &target = c.target, &mask = c.mask;
  const std::vector<torch::Tensor>& raw = c.raw;
  const RenderResult& r = c.r;
  // A sensor depth around the scene's, with holes (0) on about a fifth of the pixels (drawn after the mask).
  const torch::Tensor sensor =
      torch::where(torch::rand({h, w}, torch::kCUDA) > 0.2, 2.0f + torch::rand({h, w}, torch::kCUDA), torch::zeros({h, w}, torch::kCUDA));
  const double weight = 0.3;
  const torch::Tensor loss = photometricLoss(r.color * mask, target) + weight * depthL1Loss(r.depth, sensor, mask);
  loss.backward();

  const RawRenderPass pass({raw[0], raw[1], raw[2], raw[3], raw[4], raw[5]}, c.cam, c.set);
  const auto [value, d_rendered] = photometricLossAndGradient(pass.color * mask, target);
  const auto [depth_value, d_depth] = depthL1LossAndGradient(pass.depth, sensor, mask);
  EXPECT_NEAR(value.item<double>() + weight * depth_value.item<double>(), loss.item<double>(), 1e-6);
  EXPECT_GT(depth_value.item<float>(), 0.1f);  // the term is not vacuous here
  const std::array<torch::Tensor, 7> g = pass.backward(d_rendered * mask, d_depth * weight);
  const std::array<torch::Tensor, 7> g_colour_only = pass.backward(d_rendered * mask);
  expectAutogradGradients(raw, r, g);
  // The depth reaches the geometry (means, scales, opacities), not the colours.
  EXPECT_GT(relativeError(g[0], g_colour_only[0]), 1e-3);
  EXPECT_GT(relativeError(g[3], g_colour_only[3]), 1e-3);
  EXPECT_LE(relativeError(g[4], g_colour_only[4]), 1e-6);
}

TEST_F(MapperCoreGpu, ModelRenderOnCudaUsesRawParametersAndMatchesCpu) {
  // GaussianModel::render on CUDA takes the raw-parameter path; the model's own leaves get the gradients.
  auto build = [](torch::Device dev) {
    torch::manual_seed(23);
    GaussianModel m(3, dev, torch::kFloat32);
    const int n = 2000;
    const torch::Tensor xy = (torch::rand({n, 2}) - 0.5) * 2.0, z = 2.0 + torch::rand({n, 1});
    m.add(torch::cat({xy, z}, 1), torch::rand({n, 3}), 0.01 + 0.03 * torch::rand({n, 3}), 0.2 + 0.6 * torch::rand({n}), 3);
    m.setActiveShDegree(3);
    return m;
  };
  GaussianModel mc = build(torch::kCPU), mg = build(torch::kCUDA);
  PinholeIntrinsics k = geogs::test::pinhole(200, 150, 150, 150, 100, 75);
  const raster::CameraParams cam = makeCameraParams(k, Eigen::Isometry3d::Identity());
  torch::manual_seed(24);
  const torch::Tensor w = torch::randn({3, k.height, k.width});
  const RenderResult rc = mc.render(cam), rg = mg.render(cam);
  (rc.color * w).sum().backward();
  (rg.color * w.cuda()).sum().backward();
  EXPECT_LE((rc.color - rg.color.cpu()).abs().max().item<float>(), 1e-4f);
  for (int g = 0; g < kNumParamGroups; ++g) {
    const torch::Tensor gc = mc.param(static_cast<ParamGroup>(g)).grad(), gg = mg.param(static_cast<ParamGroup>(g)).grad();
    ASSERT_TRUE(gg.defined()) << g;
    EXPECT_TRUE(gg.is_contiguous()) << g;  // straight from the kernel, no strided slice of a cat
    EXPECT_GE(cosine(gc, gg), 0.9999) << g;
  }
}

TEST_F(MapperCoreGpu, FusedAdamMatchesTorchOpsDenseAndSparse) {
  // Five steps with fresh random gradients; the fused launch (fused_cuda, default) against the torch ops on
  // CUDA (fused_cuda = false) and on the CPU. Per-group learning rates differ (makeOptimizer).
  for (const bool sparse : {false, true}) {
    auto build = [](torch::Device dev) {
      torch::manual_seed(31);
      GaussianModel m(3, dev, torch::kFloat32);
      const int n = 777;  // not a multiple of 4 or 256
      m.add(torch::randn({n, 3}), torch::rand({n, 3}), 0.002 + 0.05 * torch::rand({n, 3}), 0.05 + 0.9 * torch::rand({n}), 3);
      return m;
    };
    GaussianModel mf = build(torch::kCUDA), mt = build(torch::kCUDA), mc = build(torch::kCPU);
    AdamOptions fused, plain;
    fused.sparse_visibility = plain.sparse_visibility = sparse;
    plain.fused_cuda = false;
    Adam af = mf.makeOptimizer(GaussianLearningRates{}, 1.7, fused), at = mt.makeOptimizer(GaussianLearningRates{}, 1.7, plain),
         ac = mc.makeOptimizer(GaussianLearningRates{}, 1.7, plain);
    torch::manual_seed(32);
    for (int step = 0; step < 5; ++step) {
      const torch::Tensor visible = torch::rand({777}) > 0.4;
      for (int g = 0; g < kNumParamGroups; ++g) {
        const auto pg = static_cast<ParamGroup>(g);
        const torch::Tensor grad = 1e-3 * torch::randn_like(mc.param(pg));
        mc.param(pg).mutable_grad() = grad;
        mf.param(pg).mutable_grad() = grad.cuda();
        mt.param(pg).mutable_grad() = grad.cuda();
      }
      af.step(visible.cuda());
      at.step(visible.cuda());
      ac.step(visible);
    }
    for (int g = 0; g < kNumParamGroups; ++g) {
      const auto pg = static_cast<ParamGroup>(g);
      EXPECT_EQ(af.group(g).step, 5) << g;
      EXPECT_TRUE(torch::allclose(mf.param(pg).cpu(), mt.param(pg).cpu(), 1e-5, 1e-7)) << "fused vs torch CUDA, group " << g;
      EXPECT_TRUE(torch::allclose(mf.param(pg).cpu(), mc.param(pg), 1e-5, 1e-7)) << "fused vs CPU, group " << g;
      EXPECT_TRUE(torch::allclose(af.group(g).exp_avg_sq.cpu(), ac.group(g).exp_avg_sq, 1e-4, 1e-12)) << g;
      // The step really moved the parameters (Adam's first steps move by ~lr).
      EXPECT_GT((mf.param(pg).cpu() - build(torch::kCPU).param(pg)).abs().max().item<float>(), 0.f) << g;
    }
    if (sparse) {
      // A row invisible in every step keeps its value exactly: make row 0 invisible throughout.
      GaussianModel a = build(torch::kCUDA), b = build(torch::kCUDA);
      Adam aa = a.makeOptimizer(GaussianLearningRates{}, 1.0, fused);
      torch::Tensor vis = torch::ones({777}, torch::TensorOptions().dtype(torch::kBool).device(torch::kCUDA));
      vis[0] = false;
      for (int g = 0; g < kNumParamGroups; ++g) a.param(static_cast<ParamGroup>(g)).mutable_grad() = torch::ones_like(a.param(static_cast<ParamGroup>(g)));
      aa.step(vis);
      for (int g = 0; g < kNumParamGroups; ++g) {
        const auto pg = static_cast<ParamGroup>(g);
        EXPECT_TRUE(torch::equal(a.param(pg)[0].cpu(), b.param(pg)[0].cpu())) << g;
        EXPECT_FALSE(torch::equal(a.param(pg)[1].cpu(), b.param(pg)[1].cpu())) << g;
      }
    }
  }
}

TEST_F(MapperCoreGpu, FusedDensificationStatsMatchTorchOps) {
  // Two accumulations with random NDC gradients and radii (a third culled) on CUDA vs the CPU torch ops.
  auto build = [](torch::Device dev) {
    torch::manual_seed(41);
    GaussianModel m(0, dev, torch::kFloat32);
    m.add(torch::randn({1000, 3}), torch::rand({1000, 3}), 0.01 + 0.01 * torch::rand({1000, 3}), 0.5 + 0.4 * torch::rand({1000}), 0);
    return m;
  };
  GaussianModel mc = build(torch::kCPU), mg = build(torch::kCUDA);
  torch::manual_seed(42);
  for (int it = 0; it < 2; ++it) {
    const torch::Tensor g2 = torch::randn({1000, 2}) * 1e-3;
    const torch::Tensor radii = (torch::randint(0, 3, {1000}) > 0).to(torch::kInt32) * torch::randint(1, 40, {1000}).to(torch::kInt32);
    for (GaussianModel* m : {&mc, &mg}) {
      RenderResult r;
      r.means2d = torch::zeros({1000, 2}, torch::TensorOptions().device(m->device())).requires_grad_(true);
      r.means2d.mutable_grad() = g2.to(m->device());
      r.radii = radii.to(m->device());
      r.visibility = r.radii > 0;
      m->addDensificationStats(r);
    }
  }
  EXPECT_TRUE(torch::allclose(mc.gradAccum(), mg.gradAccum().cpu(), 1e-6, 1e-9));
  EXPECT_TRUE(torch::equal(mc.gradDenom(), mg.gradDenom().cpu()));
  EXPECT_TRUE(torch::equal(mc.maxRadii2D(), mg.maxRadii2D().cpu()));
  EXPECT_GT(mc.gradDenom().max().item<float>(), 1.5f);  // some Gaussians were visible twice
  EXPECT_EQ(mc.gradDenom().min().item<float>(), 0.f);   // and some never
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

TEST_F(MapperCoreGpu, KnnKernelEqualsTheHostGridBitForBit) {
  // The clouds of the host searches' own tests: image points (uniform, integer pixels with duplicates, a
  // lattice with many equal distances, coincident points, fewer points than k + 1) and 3D surfaces with a far
  // outlier; k from 1 to the maximum. The kernel scans every point, the grid only nearby cells: equal doubles.
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> U(-0.5f, 639.5f), V(-0.5f, 479.5f), X(-2.f, 2.f), D(0.5f, 4.f);
  std::uniform_int_distribution<int> Px(0, 639), Py(0, 479);
  std::normal_distribution<float> N(0.f, 0.01f);
  std::vector<std::pair<int, std::vector<float>>> clouds;  // (dim, points)
  for (int n : {1, 2, 3, 5, 40, 5000, 30000}) {
    std::vector<float> p;
    for (int i = 0; i < n; ++i) p.insert(p.end(), {U(rng), V(rng)});
    clouds.emplace_back(2, p);
  }
  {
    std::vector<float> p;
    for (int i = 0; i < 20000; ++i) p.insert(p.end(), {static_cast<float>(Px(rng)), static_cast<float>(Py(rng))});
    for (int i = 0; i < 2000; ++i) p.insert(p.end(), {p[2 * i], p[2 * i + 1]});
    for (int y = 0; y < 480; y += 7)
      for (int x = 0; x < 640; x += 7) p.insert(p.end(), {static_cast<float>(x) + 0.25f, static_cast<float>(y)});
    for (int i = 0; i < 50; ++i) p.insert(p.end(), {12.5f, 7.f});
    clouds.emplace_back(2, p);
  }
  for (int n : {2, 4, 5000}) {
    std::vector<float> p;
    for (int i = 0; i < n; ++i) p.insert(p.end(), {X(rng), X(rng), D(rng)});
    clouds.emplace_back(3, p);
  }
  {
    std::vector<float> p;
    for (int i = 0; i < 8000; ++i) p.insert(p.end(), {X(rng), 1.2f + N(rng), D(rng)});
    for (int i = 0; i < 8000; ++i) p.insert(p.end(), {X(rng), 0.6f * X(rng), 4.f + N(rng)});
    for (int i = 0; i < 500; ++i) p.insert(p.end(), {p[3 * i], p[3 * i + 1], p[3 * i + 2]});
    p.insert(p.end(), {30.f, -5.f, 39.f});
    clouds.emplace_back(3, p);
  }
  int compared = 0;
  for (int k : {1, 3, 8, 32}) {
    for (const auto& [dim, p] : clouds) {
      const int64_t n = static_cast<int64_t>(p.size()) / dim;
      const std::vector<double> host = dim == 2 ? detail::meanSquaredKnnDistances2dGrid(p.data(), n, k)
                                                : detail::meanSquaredKnnDistances3dGrid(p.data(), n, k);
      const torch::Tensor pts = torch::from_blob(const_cast<float*>(p.data()), {n, dim}, torch::kFloat32).to(torch::kCUDA);
      const torch::Tensor gpu = detail::meanSquaredKnnDistancesOf(pts, k);
      ASSERT_TRUE(gpu.is_cuda());
      const torch::Tensor got = gpu.cpu();
      const torch::Tensor want = torch::from_blob(const_cast<double*>(host.data()), {n}, torch::kFloat64);
      EXPECT_TRUE(torch::equal(got, want)) << "dim " << dim << ", n " << n << ", k " << k << ": max |diff| "
                                           << (got - want).abs().max().item<double>();
      ++compared;
    }
  }
  EXPECT_EQ(compared, 4 * 12);
}

TEST_F(MapperCoreGpu, SeedingScalesAndFootprintsOnCudaMatchCpu) {
  // The seeding functions over the kernel: knnScales on the same points gives the same floats on both
  // devices; setFootprintSpacing projects on the seeds' device (a float matmul, so not bit for bit) and then
  // gives the same spacings to 1e-5 relative, the seeds outside the image keeping theirs on both.
  torch::manual_seed(31);
  const int64_t n = 6000;
  // Depth 1-4 m, ~64 % of the points inside the 320x240 view below.
  const torch::Tensor z = torch::rand({n, 1}) * 3 + 1;
  const torch::Tensor pts = torch::cat({(torch::rand({n, 1}) * 2 - 1) * 0.8 * z, (torch::rand({n, 1}) * 2 - 1) * 0.6 * z, z}, 1);
  const torch::Tensor fallback = torch::full({n}, 0.01f);
  const torch::Tensor cpu_scales = knnScales(pts, 3, fallback);
  const torch::Tensor gpu_scales = knnScales(pts.to(torch::kCUDA), 3, fallback.to(torch::kCUDA));
  ASSERT_TRUE(gpu_scales.is_cuda());
  EXPECT_TRUE(torch::equal(cpu_scales, gpu_scales.cpu()));
  const PinholeIntrinsics K = geogs::test::pinhole(320, 240, 250, 250, 159.5, 119.5);
  auto seedsOn = [&](const torch::Device& dev, int64_t rows, int64_t from) {
    GaussianSeeds s;
    s.points_in_world = pts.narrow(0, from, rows).to(dev);
    s.colors = torch::zeros({rows, 3}, torch::TensorOptions().device(dev));
    s.depths = s.points_in_world.select(1, 2).contiguous();
    s.mean_focal = torch::full({rows}, 250.f, torch::TensorOptions().device(dev));
    s.source_keyframe = torch::zeros({rows}, torch::TensorOptions().dtype(torch::kInt64).device(dev));
    s.spacing_px = torch::full({rows}, 7.f, torch::TensorOptions().device(dev));
    return s;
  };
  GaussianSeeds a = seedsOn(torch::kCPU, 4000, 0), b = seedsOn(torch::kCPU, 2000, 4000);
  GaussianSeeds ga = seedsOn(torch::kCUDA, 4000, 0), gb = seedsOn(torch::kCUDA, 2000, 4000);
  Eigen::Isometry3d T_cam_world = Eigen::Isometry3d::Identity();
  T_cam_world.translation() = Eigen::Vector3d(0.1, -0.05, 0.2);
  setFootprintSpacing({&a, &b}, T_cam_world, K, 3);
  setFootprintSpacing({&ga, &gb}, T_cam_world, K, 3);
  ASSERT_TRUE(ga.spacing_px.is_cuda());
  for (auto [c, g] : {std::make_pair(&a, &ga), std::make_pair(&b, &gb)}) {
    EXPECT_LE(relativeError(c->spacing_px, g->spacing_px), 1e-5);
    // Some seeds project outside the 320x240 view and keep their 7 px; most got a footprint.
    const int64_t kept = (c->spacing_px == 7.f).sum().item<int64_t>();
    EXPECT_GT(kept, 0);
    EXPECT_LT(kept, c->size() / 2);
    EXPECT_EQ(kept, (g->spacing_px == 7.f).sum().item<int64_t>());
  }
}

TEST_F(MapperCoreGpu, SmoothingFilterMatchesCpu) {
  // 2000 Gaussians 1.5-4.5 m in front of two views (one 0.5 m to the side, other intrinsics): the
  // filter variance, the filtered render and the gradients through the filter agree across devices.
  PinholeIntrinsics k = geogs::test::pinhole(160, 120, 120, 120, 80, 60);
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
    EXPECT_LE(relativeError(oc[i], og[i]), 1e-3) << names[i];
  }
  // The filter is active: the same model unfiltered renders differently.
  GaussianModel plain = build(torch::kCUDA);
  torch::NoGradGuard no_grad;
  EXPECT_GT((plain.render(cam).color.cpu() - oc[0]).abs().max().item<float>(), 1e-3f);
}

}  // namespace
}  // namespace geogs::mapper
