// Losses: SSIM against a direct per-pixel windowed computation, SSIM(x, x) = 1, L1 / PSNR closed
// forms, the photometric mix, gradients by finite differences, option checks.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <limits>

#include "core/error.h"
#include "gaussian_mapper/losses.h"

namespace geogs::mapper {
namespace {

const auto kD = torch::TensorOptions().dtype(torch::kFloat64);

TEST(Losses, SsimOfImageWithItselfIsOne) {
  torch::manual_seed(1);
  const torch::Tensor img = torch::rand({3, 20, 17}, kD);
  EXPECT_NEAR(ssim(img, img).item<double>(), 1.0, 1e-12);
  EXPECT_TRUE(torch::allclose(ssimMap(img, img), torch::ones_like(img), 0, 1e-12));
  // Batched input gives the same value.
  EXPECT_NEAR(ssim(img.unsqueeze(0), img.unsqueeze(0)).item<double>(), 1.0, 1e-12);
}

TEST(Losses, SsimMatchesDirectWindowedComputation) {
  // Reference: for every pixel, Gaussian-weighted local statistics summed explicitly over the
  // 11x11 window, pixels outside the image counting as 0 with their weight kept (zero padding),
  // then Wang et al.'s formula.
  torch::manual_seed(2);
  const int c = 2, h = 7, w = 9;
  const torch::Tensor a = torch::rand({c, h, w}, kD), b = torch::rand({c, h, w}, kD);
  const SsimOptions o;
  const int r = o.window_size / 2;
  double g[11], gsum = 0;
  for (int i = 0; i < 11; ++i) gsum += (g[i] = std::exp(-double((i - r) * (i - r)) / (2 * o.sigma * o.sigma)));
  for (double& x : g) x /= gsum;
  const torch::Tensor map = ssimMap(a, b, o);
  double mean_ref = 0;
  for (int ch = 0; ch < c; ++ch)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        double ma = 0, mb = 0, saa = 0, sbb = 0, sab = 0;
        for (int dy = -r; dy <= r; ++dy)
          for (int dx = -r; dx <= r; ++dx) {
            const int yy = y + dy, xx = x + dx;
            if (yy < 0 || yy >= h || xx < 0 || xx >= w) continue;
            const double wt = g[dy + r] * g[dx + r];
            const double va = a[ch][yy][xx].item<double>(), vb = b[ch][yy][xx].item<double>();
            ma += wt * va;
            mb += wt * vb;
            saa += wt * va * va;
            sbb += wt * vb * vb;
            sab += wt * va * vb;
          }
        const double va2 = saa - ma * ma, vb2 = sbb - mb * mb, cov = sab - ma * mb;
        const double ref = (2 * ma * mb + o.c1) * (2 * cov + o.c2) / ((ma * ma + mb * mb + o.c1) * (va2 + vb2 + o.c2));
        EXPECT_NEAR(map[ch][y][x].item<double>(), ref, 1e-12) << ch << "," << y << "," << x;
        mean_ref += ref;
      }
  EXPECT_NEAR(ssim(a, b, o).item<double>(), mean_ref / (c * h * w), 1e-12);
  EXPECT_LT(mean_ref / (c * h * w), 0.9);  // independent noise images are dissimilar
}

TEST(Losses, L1PsnrAndPhotometricClosedForms) {
  torch::manual_seed(3);
  const torch::Tensor a = torch::rand({3, 8, 8}, kD);
  const torch::Tensor b = a + 0.1;
  EXPECT_NEAR(l1Loss(a, b).item<double>(), 0.1, 1e-12);
  EXPECT_NEAR(psnr(a, b), 20.0, 1e-9);  // MSE = 0.01 -> 10 log10(1 / 0.01)
  EXPECT_EQ(psnr(a, a), std::numeric_limits<double>::infinity());
  PhotometricLossOptions o;
  const double expected = 0.8 * 0.1 + 0.2 * (1.0 - ssim(a, b).item<double>());
  EXPECT_NEAR(photometricLoss(a, b, o).item<double>(), expected, 1e-12);
  o.lambda_dssim = 0.0;
  EXPECT_NEAR(photometricLoss(a, b, o).item<double>(), 0.1, 1e-12);
}

TEST(Losses, PhotometricLossGradientMatchesFiniteDifferences) {
  torch::manual_seed(4);
  const torch::Tensor target = torch::rand({3, 12, 10}, kD);
  torch::Tensor x = torch::rand({3, 12, 10}, kD).requires_grad_(true);
  photometricLoss(x, target).backward();
  const torch::Tensor grad = x.grad().view({-1});
  const double h = 1e-6;
  for (int64_t i = 0; i < grad.numel(); i += 17) {
    torch::Tensor xp = x.detach().clone(), xm = x.detach().clone();
    xp.view({-1})[i] += h;
    xm.view({-1})[i] -= h;
    const double fd = (photometricLoss(xp, target).item<double>() - photometricLoss(xm, target).item<double>()) / (2 * h);
    EXPECT_NEAR(grad[i].item<double>(), fd, 1e-7) << i;
  }
}

TEST(Losses, DepthL1ClosedFormGradientAndInvalidPixels) {
  // 2x3 sensor depth with two holes (0) and a mask that halves one pixel: the loss is the weighted mean of
  // |rendered - sensor| over the valid pixels only, by hand.
  const torch::Tensor sensor = torch::tensor({1.0, 0.0, 2.0, 3.0, 2.5, 0.0}, kD).view({2, 3});
  const torch::Tensor rendered = torch::tensor({1.5, 9.0, 1.0, 3.0, 2.0, -4.0}, kD).view({1, 2, 3});
  const torch::Tensor mask = torch::tensor({1.0, 1.0, 0.5, 1.0, 1.0, 1.0}, kD).view({1, 2, 3});
  // weights 1, 0, 0.5, 1, 1, 0; |diffs| 0.5, -, 1, 0, 0.5, -.
  const double expected = (0.5 + 0.5 * 1.0 + 0.0 + 0.5) / 3.5;
  EXPECT_NEAR(depthL1Loss(rendered, sensor, mask).item<double>(), expected, 1e-12);
  EXPECT_NEAR(depthL1Loss(rendered, sensor, torch::Tensor()).item<double>(), (0.5 + 1.0 + 0.0 + 0.5) / 4.0, 1e-12);
  const auto [value, grad] = depthL1LossAndGradient(rendered, sensor, mask);
  EXPECT_NEAR(value.item<double>(), expected, 1e-12);
  // Against autograd and central differences (away from the kink at a zero difference).
  torch::manual_seed(5);
  const torch::Tensor s2 = torch::where(torch::rand({9, 7}, kD) > 0.3, 1.0 + torch::rand({9, 7}, kD), torch::zeros({9, 7}, kD));
  const torch::Tensor m2 = torch::rand({1, 9, 7}, kD);
  torch::Tensor x = (1.0 + torch::rand({1, 9, 7}, kD)).requires_grad_(true);
  depthL1Loss(x, s2, m2).backward();
  const torch::Tensor g2 = depthL1LossAndGradient(x.detach(), s2, m2).second;
  EXPECT_LE((g2 - x.grad()).abs().max().item<double>(), 1e-15);
  const double h = 1e-7;
  for (int64_t i = 0; i < x.numel(); i += 5) {
    torch::Tensor xp = x.detach().clone(), xm = x.detach().clone();
    xp.view({-1})[i] += h;
    xm.view({-1})[i] -= h;
    const double fd = (depthL1Loss(xp, s2, m2).item<double>() - depthL1Loss(xm, s2, m2).item<double>()) / (2 * h);
    EXPECT_NEAR(g2.view({-1})[i].item<double>(), fd, 1e-7) << i;
  }
  // No valid pixel: zero loss and gradient, not NaN; a size mismatch is an input error.
  EXPECT_EQ(depthL1Loss(rendered, torch::zeros({2, 3}, kD), mask).item<double>(), 0.0);
  EXPECT_THROW(depthL1Loss(rendered, torch::zeros({3, 3}, kD), mask), InputError);
}

TEST(Losses, FloatAndMismatchesAndOptions) {
  const torch::Tensor a = torch::rand({3, 16, 16});
  EXPECT_EQ(ssim(a, a).scalar_type(), torch::kFloat32);
  EXPECT_NEAR(ssim(a, a).item<float>(), 1.0f, 1e-5f);
  EXPECT_THROW(l1Loss(a, torch::rand({3, 16, 15})), InputError);
  EXPECT_THROW(ssim(torch::rand({16, 16}), torch::rand({16, 16})), InputError);
  SsimOptions so;
  so.window_size = 10;
  try {
    so.Check();
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("window_size"), std::string::npos);
  }
  PhotometricLossOptions po;
  po.lambda_dssim = 1.5;
  EXPECT_THROW(po.Check(), InputError);
  EXPECT_THROW(psnr(a, a, 0.0), InputError);
}

}  // namespace
}  // namespace geogs::mapper
