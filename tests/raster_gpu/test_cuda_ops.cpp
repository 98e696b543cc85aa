// Fused CUDA ops (cuda_rasterizer/cuda_ops.h) against independent double-precision references:
// the L1 + D-SSIM loss against a direct (non-separable) 11x11 window evaluation, its gradient
// against central finite differences of that reference, and the Adam step against the
// torch.optim.Adam recurrence written out on the host.
#include <cstdio>

#include "cuda_rasterizer/cuda_ops.h"
#include "tests/raster_gpu/gpu_test_util.h"

namespace geogs::raster::test {
namespace {

/// (1 - lambda) mean|x - y| + lambda (1 - mean SSIM), SSIM with the 2D Gaussian window summed
/// directly over the 11x11 neighbourhood, zero padding (3DGS ssim()).
double lossReference(const std::vector<double>& x, const std::vector<double>& y, int C, int H, int W,
                     const L1DssimOptions& o) {
  double g[kSsimWindow], gs = 0;
  for (int k = 0; k < kSsimWindow; ++k) {
    const double d = k - kSsimWindow / 2;
    const double sigma = kSsimSigma;
    g[k] = std::exp(-d * d / (2.0 * sigma * sigma));
    gs += g[k];
  }
  for (double& v : g) v /= gs;
  double l1 = 0, ssim = 0;
  const int r = kSsimWindow / 2;
  const double c1 = o.c1, c2 = o.c2, lambda = o.lambda_dssim;
  for (int c = 0; c < C; ++c)
    for (int py = 0; py < H; ++py)
      for (int px = 0; px < W; ++px) {
        double mx = 0, my = 0, exx = 0, eyy = 0, exy = 0;
        for (int dy = -r; dy <= r; ++dy)
          for (int dx = -r; dx <= r; ++dx) {
            const int qy = py + dy, qx = px + dx;
            if (qy < 0 || qy >= H || qx < 0 || qx >= W) continue;
            const double w = g[dy + r] * g[dx + r];
            const double a = x[(c * H + qy) * W + qx], b = y[(c * H + qy) * W + qx];
            mx += w * a, my += w * b, exx += w * a * a, eyy += w * b * b, exy += w * a * b;
          }
        const double sxx = exx - mx * mx, syy = eyy - my * my, sxy = exy - mx * my;
        ssim += (2 * mx * my + c1) * (2 * sxy + c2) / ((mx * mx + my * my + c1) * (sxx + syy + c2));
        const size_t i = (static_cast<size_t>(c) * H + py) * W + px;
        l1 += std::abs(x[i] - y[i]);
      }
  const double n = static_cast<double>(C) * H * W;
  return (1 - lambda) * l1 / n + lambda * (1 - ssim / n);
}

TEST(CudaOps, L1DssimMatchesDirectReferenceAndFiniteDifferences) {
  if (!cudaKernelsAvailable()) GTEST_SKIP() << "no CUDA device";
  const int C = 3, H = 37, W = 45;  // partial 16x16 tiles on both axes
  const size_t n = static_cast<size_t>(C) * H * W;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::normal_distribution<double> N01(0.0, 1.0);
  std::vector<double> xd(n), yd(n);
  for (size_t i = 0; i < n; ++i) {
    yd[i] = U(rng);
    // Perturbed copy, never equal to the target (|x - y| is not differentiable there).
    xd[i] = std::clamp(yd[i] + 0.15 * N01(rng), 0.0, 1.0);
    if (std::abs(xd[i] - yd[i]) < 1e-3) xd[i] = yd[i] + 2e-3;
  }
  std::vector<float> xf(xd.begin(), xd.end()), yf(yd.begin(), yd.end());
  for (size_t i = 0; i < n; ++i) xd[i] = xf[i], yd[i] = yf[i];  // reference sees the same float inputs
  L1DssimOptions opt;
  DeviceBuffer<float> x(xf), y(yf), loss(1), grad(n);
  DeviceBuffer<char> ws(l1DssimWorkspaceBytes(C, H, W));
  grad.poison();
  l1DssimLossCuda(x.get(), y.get(), C, H, W, opt, loss.get(), grad.get(), ws.get(), nullptr);
  cudaCheck(cudaDeviceSynchronize(), "sync");
  const double loss_gpu = loss.download()[0];
  const std::vector<float> gf = grad.download();
  const std::vector<double> g(gf.begin(), gf.end());
  const double loss_ref = lossReference(xd, yd, C, H, W, opt);
  std::printf("[l1+dssim %dx%dx%d] loss cuda %.8f ref %.8f rel %.2e\n", C, H, W, loss_gpu, loss_ref,
              std::abs(loss_gpu - loss_ref) / loss_ref);
  EXPECT_NEAR(loss_gpu, loss_ref, 2e-5 * loss_ref);

  double gmax = 0;
  for (double v : g) {
    ASSERT_TRUE(std::isfinite(v));
    gmax = std::max(gmax, std::abs(v));
  }
  // Per-element central differences (h = 1e-5 in double: truncation ~h^2, far below float noise).
  const double h = 1e-5;
  double worst = 0;
  for (int t = 0; t < 60; ++t) {
    const size_t i = static_cast<size_t>(U(rng) * n) % n;
    std::vector<double> xp = xd, xm = xd;
    xp[i] += h, xm[i] -= h;
    const double fd = (lossReference(xp, yd, C, H, W, opt) - lossReference(xm, yd, C, H, W, opt)) / (2 * h);
    worst = std::max(worst, std::abs(fd - g[i]) / gmax);
  }
  // Directional derivatives along random directions test every element at once.
  double worst_dir = 0;
  for (int t = 0; t < 4; ++t) {
    std::vector<double> v(n), xp = xd, xm = xd;
    double gv = 0;
    for (size_t i = 0; i < n; ++i) v[i] = N01(rng), xp[i] += h * v[i], xm[i] -= h * v[i], gv += g[i] * v[i];
    const double fd = (lossReference(xp, yd, C, H, W, opt) - lossReference(xm, yd, C, H, W, opt)) / (2 * h);
    worst_dir = std::max(worst_dir, std::abs(fd - gv) / std::abs(fd));
  }
  std::printf("  grad: worst element |cuda - fd| / max|g| %.2e, worst directional rel err %.2e\n", worst, worst_dir);
  EXPECT_LE(worst, 2e-3);
  EXPECT_LE(worst_dir, 2e-3);

  // Loss only (no gradient buffer) gives the same value.
  l1DssimLossCuda(x.get(), y.get(), C, H, W, opt, loss.get(), nullptr, ws.get(), nullptr);
  EXPECT_NEAR(static_cast<double>(loss.download()[0]), loss_gpu, 1e-7);

  // Identical images: SSIM = 1, L1 = 0, loss 0.
  l1DssimLossCuda(y.get(), y.get(), C, H, W, opt, loss.get(), nullptr, ws.get(), nullptr);
  EXPECT_NEAR(static_cast<double>(loss.download()[0]), 0.0, 1e-6);

  L1DssimOptions bad;
  bad.lambda_dssim = 1.5f;
  try {
    l1DssimLossCuda(x.get(), y.get(), C, H, W, bad, loss.get(), nullptr, ws.get(), nullptr);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("lambda_dssim"), std::string::npos) << e.what();
  }
}

void expectAdamMatchesReference(size_t n, Activation act) {
  std::mt19937 rng(static_cast<uint32_t>(n) + static_cast<uint32_t>(act));
  std::normal_distribution<double> N01(0.0, 1.0);
  std::vector<float> p(n), m(n, 0.f), v(n, 0.f);
  for (float& x : p) x = static_cast<float>(N01(rng));
  std::vector<double> pd(p.begin(), p.end()), md(n, 0.0), vd(n, 0.0);
  DeviceBuffer<float> dp(p), dm(m), dv(v), dg(n), da(n);
  AdamOptions opt;
  opt.eps = 1e-8f;  // keeps the comparison well conditioned for gradients near zero
  const float lr = 1e-2f;
  auto act_of = [act](double x) {
    return act == Activation::kExp ? std::exp(x) : act == Activation::kSigmoid ? 1 / (1 + std::exp(-x)) : x;
  };
  for (int step = 1; step <= 3; ++step) {
    std::vector<float> g(n);
    for (float& x : g) x = static_cast<float>(0.3 * N01(rng));
    dg.upload(g);
    da.poison();
    adamStepCuda(dp.get(), dg.get(), dm.get(), dv.get(), n, lr, step, act, da.get(), opt, nullptr);
    for (size_t i = 0; i < n; ++i) {
      double gi = static_cast<double>(g[i]);
      if (act == Activation::kExp) gi *= std::exp(pd[i]);
      if (act == Activation::kSigmoid) gi *= act_of(pd[i]) * (1 - act_of(pd[i]));
      md[i] = 0.9 * md[i] + 0.1 * gi;
      vd[i] = 0.999 * vd[i] + 0.001 * gi * gi;
      const double mhat = md[i] / (1 - std::pow(0.9, step));
      const double denom = std::sqrt(vd[i]) / std::sqrt(1 - std::pow(0.999, step)) + 1e-8;
      pd[i] -= static_cast<double>(lr) * mhat / denom;
    }
  }
  const std::vector<float> pgf = dp.download(), agf = da.download();
  const std::vector<double> pg(pgf.begin(), pgf.end()), ag(agf.begin(), agf.end());
  double worst_p = 0, worst_a = 0;
  for (size_t i = 0; i < n; ++i) {
    worst_p = std::max(worst_p, std::abs(pg[i] - pd[i]));
    worst_a = std::max(worst_a, std::abs(ag[i] - act_of(pd[i])) / std::max(1.0, std::abs(act_of(pd[i]))));
  }
  // Each step moves a parameter by ~lr; float rounding of the update is ~1e-7 relative.
  EXPECT_LE(worst_p, 1e-5) << "n=" << n << " act=" << static_cast<int>(act);
  EXPECT_LE(worst_a, 1e-5) << "n=" << n << " act=" << static_cast<int>(act);
}

TEST(CudaOps, AdamMatchesTorchRecurrence) {
  if (!cudaKernelsAvailable()) GTEST_SKIP() << "no CUDA device";
  for (size_t n : {size_t{1024}, size_t{1001}})  // float4 path and scalar path
    for (Activation a : {Activation::kIdentity, Activation::kExp, Activation::kSigmoid})
      expectAdamMatchesReference(n, a);
  AdamOptions bad;
  bad.beta2 = 1.f;
  EXPECT_THROW(bad.Check(), InputError);
}

}  // namespace
}  // namespace geogs::raster::test
