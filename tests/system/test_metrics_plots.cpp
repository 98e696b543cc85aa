// CPU image metrics against closed forms and a brute-force reference; plot drawing properties.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"
#include "system/image_metrics.h"
#include "system/plots.h"

using namespace geogs;
using namespace geogs::system;

namespace {

ImageF randomImage(int w, int h, int c, unsigned seed) {
  ImageF im(w, h, c);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  for (size_t i = 0; i < im.size(); ++i) im.data()[i] = u(rng);
  return im;
}

// SSIM straight from the definition: for each pixel, sum the 2D Gaussian window over in-image
// neighbours (zero padding), no separability. Independent of the implementation under test.
double bruteForceSsim(const ImageF& a, const ImageF& b) {
  const int w = a.width(), h = a.height(), C = a.channels(), r = 5;
  const double sigma = 1.5, c1 = 1e-4, c2 = 9e-4;
  double g[11], gs = 0;
  for (int i = 0; i < 11; ++i) gs += (g[i] = std::exp(-(i - r) * (i - r) / (2 * sigma * sigma)));
  double total = 0;
  for (int c = 0; c < C; ++c)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        double mx = 0, my = 0, sxx = 0, syy = 0, sxy = 0;
        for (int dy = -r; dy <= r; ++dy)
          for (int dx = -r; dx <= r; ++dx) {
            const int xx = x + dx, yy = y + dy;
            if (xx < 0 || yy < 0 || xx >= w || yy >= h) continue;
            const double wgt = g[dx + r] * g[dy + r] / (gs * gs);
            const double va = a.at(xx, yy, c), vb = b.at(xx, yy, c);
            mx += wgt * va; my += wgt * vb; sxx += wgt * va * va; syy += wgt * vb * vb; sxy += wgt * va * vb;
          }
        const double vx = sxx - mx * mx, vy = syy - my * my, cxy = sxy - mx * my;
        total += (2 * mx * my + c1) * (2 * cxy + c2) / ((mx * mx + my * my + c1) * (vx + vy + c2));
      }
  return total / (static_cast<double>(w) * h * C);
}

int countColor(const ImageRGB8& im, Rgb c) {
  int n = 0;
  for (int y = 0; y < im.height(); ++y)
    for (int x = 0; x < im.width(); ++x)
      if (im.at(x, y, 0) == c[0] && im.at(x, y, 1) == c[1] && im.at(x, y, 2) == c[2]) ++n;
  return n;
}

}  // namespace

TEST(ImageMetrics, PsnrOfAConstantOffsetIsClosedForm) {
  ImageF a(20, 10, 3, 0.4f), b(20, 10, 3, 0.45f);
  // MSE = 0.05^2 -> PSNR = -20 log10(0.05) = 26.0206 dB.
  EXPECT_NEAR(psnr(a, b), -20.0 * std::log10(static_cast<double>(0.45f) - static_cast<double>(0.4f)), 1e-9);
  EXPECT_TRUE(std::isinf(psnr(a, a)));
  ImageF c(21, 10, 3);
  EXPECT_THROW(psnr(a, c), InputError);
}

TEST(ImageMetrics, DepthSplitPsnrIsClosedFormPerRegion) {
  // Left half with depth, right half a hole (and one NaN pixel, also invalid); offset 0.1 on the left and
  // 0.02 on the right: PSNR 20 dB and ~34 dB, pooled over two frames; the union equals the plain PSNR.
  const int W = 8, H = 4;
  ImageF a(W, H, 3, 0.5f), b(W, H, 3), depth(W, H, 1, 0.0f);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      if (x < W / 2) depth.at(x, y) = 1.5f;
      for (int c = 0; c < 3; ++c) b.at(x, y, c) = 0.5f + (x < W / 2 ? 0.1f : 0.02f);
    }
  depth.at(0, 0) = std::nanf("");
  b.at(0, 0, 0) = b.at(0, 0, 1) = b.at(0, 0, 2) = 0.52f;
  DepthSplitError e;
  e.add(a, b, depth);
  e.add(a, b, depth);
  EXPECT_NEAR(e.psnrValid(), 20.0, 1e-5);
  EXPECT_NEAR(e.psnrInvalid(), 10.0 * std::log10(1.0 / (0.02 * 0.02)), 1e-4);
  EXPECT_DOUBLE_EQ(e.invalidFraction(), 17.0 / 32.0);
  const double pooled = 10.0 * std::log10(static_cast<double>(e.values_valid + e.values_invalid) /
                                           (e.sse_valid + e.sse_invalid));
  EXPECT_NEAR(pooled, psnr(a, b), 1e-6);
  EXPECT_TRUE(std::isnan(DepthSplitError().psnrValid()));
  EXPECT_THROW(e.add(a, b, ImageF(W, H + 1, 1)), InputError);
}

TEST(ImageMetrics, AffineColourFitRecoversAKnownExposureAndIsTheLeastSquaresOptimum) {
  // b = g a + o per channel plus small noise: the fit returns g and o to the noise's precision and its MSE is
  // the noise's; perturbing the fitted gain or bias either way only raises the error (the least-squares optimum).
  const ImageF a = randomImage(40, 30, 3, 3), noise = randomImage(40, 30, 3, 4);
  const double g[3] = {1.12, 0.93, 1.0}, o[3] = {-0.05, 0.02, 0.1};
  ImageF b(40, 30, 3);
  double noise_sse = 0;
  for (int y = 0; y < 30; ++y)
    for (int x = 0; x < 40; ++x)
      for (int c = 0; c < 3; ++c) {
        const double n = 0.01 * (static_cast<double>(noise.at(x, y, c)) - 0.5);
        b.at(x, y, c) = static_cast<float>(g[c] * static_cast<double>(a.at(x, y, c)) + o[c] + n);
        noise_sse += n * n;
      }
  const AffineColourFit fit = fitAffineColour(a, b);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(fit.gain[c], g[c], 2e-3) << c;
    EXPECT_NEAR(fit.bias[c], o[c], 1e-3) << c;
  }
  EXPECT_LE(fit.mse, noise_sse / static_cast<double>(a.size()) * (1 + 1e-6));
  auto mseWith = [&](int ch, double dg, double db) {
    double s = 0;
    for (size_t i = 0; i < a.size(); ++i) {
      const int c = static_cast<int>(i % 3);
      const double gg = fit.gain[c] + (c == ch ? dg : 0), bb = fit.bias[c] + (c == ch ? db : 0);
      const double d = gg * static_cast<double>(a.data()[i]) + bb - static_cast<double>(b.data()[i]);
      s += d * d;
    }
    return s / static_cast<double>(a.size());
  };
  EXPECT_NEAR(mseWith(-1, 0, 0), fit.mse, 1e-12);
  for (int c = 0; c < 3; ++c)
    for (double e : {-1e-3, 1e-3}) {
      EXPECT_GT(mseWith(c, e, 0), fit.mse);
      EXPECT_GT(mseWith(c, 0, e), fit.mse);
    }
  // A constant render: gain 1, bias = the difference of the means.
  const AffineColourFit flat = fitAffineColour(ImageF(4, 4, 3, 0.5f), ImageF(4, 4, 3, 0.7f));
  EXPECT_DOUBLE_EQ(flat.gain[0], 1.0);
  EXPECT_NEAR(flat.bias[0], 0.2, 1e-6);
  EXPECT_THROW(fitAffineColour(a, ImageF(40, 31, 3)), InputError);
}

TEST(ImageMetrics, BoxDownsampleRecoversTheBlockMeans) {
  // A 3-channel 5x3 image of block means, each 4x4 block given a zero-sum pattern on top (+d / -d in a
  // checkerboard), plus two trailing columns and one trailing row that fill no block: the downsample returns the
  // means exactly (to float rounding) and drops the remainder.
  const int f = 4, w = 5, h = 3;
  const ImageF means = randomImage(w, h, 3, 7);
  ImageF full(w * f + 2, h * f + 1, 3, 9.0f);  // 9: the dropped remainder would show in any mean it entered
  for (int y = 0; y < h * f; ++y)
    for (int x = 0; x < w * f; ++x)
      for (int c = 0; c < 3; ++c)
        full.at(x, y, c) = means.at(x / f, y / f, c) + (((x + y) % 2) ? 0.03f : -0.03f) * static_cast<float>(c + 1);
  const ImageF down = boxDownsample(full, f);
  ASSERT_EQ(down.width(), w);
  ASSERT_EQ(down.height(), h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(down.at(x, y, c), means.at(x, y, c), 1e-6) << x << "," << y << "," << c;
  const ImageF same = boxDownsample(full, 1);
  EXPECT_EQ(same.width(), full.width());
  EXPECT_FLOAT_EQ(same.at(3, 2, 1), full.at(3, 2, 1));
  EXPECT_THROW(boxDownsample(full, 0), InputError);
  EXPECT_THROW(boxDownsample(ImageF(3, 3, 3), 4), InputError);
}

TEST(ImageMetrics, BoxDownsampleDepthAveragesOnlyValidDepth) {
  // 2x2 blocks: all valid (mean), two holes and a NaN (the one valid value), all holes (0).
  ImageF depth(6, 2, 1, 0.0f);
  depth.at(0, 0) = 1.0f, depth.at(1, 0) = 2.0f, depth.at(0, 1) = 3.0f, depth.at(1, 1) = 6.0f;
  depth.at(2, 0) = std::nanf(""), depth.at(3, 1) = 2.5f;
  const ImageF down = boxDownsampleDepth(depth, 2);
  ASSERT_EQ(down.width(), 3);
  EXPECT_FLOAT_EQ(down.at(0, 0), 3.0f);
  EXPECT_FLOAT_EQ(down.at(1, 0), 2.5f);
  EXPECT_FLOAT_EQ(down.at(2, 0), 0.0f);
  EXPECT_THROW(boxDownsampleDepth(ImageF(6, 2, 3), 2), InputError);
}

TEST(ImageMetrics, SsimOfIdenticalImagesIsOne) {
  const ImageF a = randomImage(37, 23, 3, 1);
  EXPECT_NEAR(ssim(a, a), 1.0, 1e-6);
}

TEST(ImageMetrics, SsimMatchesBruteForceDefinition) {
  const ImageF a = randomImage(29, 17, 3, 2);
  ImageF b = a;
  std::mt19937 rng(3);
  std::normal_distribution<float> n(0, 0.1f);
  for (size_t i = 0; i < b.size(); ++i) b.data()[i] = std::min(1.0f, std::max(0.0f, b.data()[i] + n(rng)));
  const double s = ssim(a, b);
  EXPECT_NEAR(s, bruteForceSsim(a, b), 1e-6);
  EXPECT_LT(s, 0.99);  // the noise must register
  EXPECT_GT(s, 0.2);
}

TEST(ImageMetrics, SsimInteriorOfConstantImagesIsLuminanceTerm) {
  // Away from the border (>= 5 px), constant images have zero variance, so SSIM reduces to the
  // luminance term (2ab + C1) / (a^2 + b^2 + C1).
  const float af = 0.3f, bf = 0.7f;
  const ImageF map = ssimMap(ImageF(30, 30, 3, af), ImageF(30, 30, 3, bf));
  const double a = static_cast<double>(af), b = static_cast<double>(bf);
  const double expect = (2.0 * a * b + 1e-4) / (a * a + b * b + 1e-4);
  for (int y = 5; y < 25; ++y)
    for (int x = 5; x < 25; ++x) ASSERT_NEAR(static_cast<double>(map.at(x, y)), expect, 1e-6) << x << "," << y;
}

TEST(ImageMetrics, OptionsAndResidual) {
  SsimOptions o;
  o.window = 10;
  try {
    o.Check();
    FAIL() << "even window accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("window = 10"), std::string::npos) << e.what();
  }
  ImageF a(2, 1, 3, 0.0f), b(2, 1, 3, 0.0f);
  b.at(1, 0, 0) = 0.3f;
  b.at(1, 0, 2) = -0.6f;
  const ImageF r = absResidual(a, b);
  EXPECT_FLOAT_EQ(r.at(0, 0), 0.0f);
  EXPECT_NEAR(r.at(1, 0), 0.3, 1e-6);  // (0.3 + 0 + 0.6) / 3
  ImageRGB8 rgb(1, 1, 3, 255);
  EXPECT_FLOAT_EQ(toFloat01(rgb).at(0, 0, 1), 1.0f);
  EXPECT_EQ(toRgb8(toFloat01(rgb)).at(0, 0, 2), 255);
}

TEST(Plots, LinesTextAndHeatColours) {
  Canvas cv(50, 30, {0, 0, 0});
  cv.line(2, 3, 40, 20, {255, 0, 0});
  EXPECT_EQ(cv.image().at(2, 3, 0), 255);
  EXPECT_EQ(cv.image().at(40, 20, 0), 255);
  const int adv = cv.text(5, 22, "10", {0, 255, 0});
  EXPECT_EQ(adv, Canvas::textWidth("10"));
  // '1' has its stem in column 2; the top row of '0' is columns 1..3.
  EXPECT_EQ(cv.image().at(5 + 2, 22 + 3, 1), 255);
  EXPECT_EQ(cv.image().at(11 + 1, 22, 1), 255);
  EXPECT_EQ(cv.image().at(11, 22, 1), 0);
  // Heat colours: luminance increases monotonically from black to near white.
  double prev = -1;
  for (int i = 0; i <= 20; ++i) {
    const Rgb c = heatColor(i / 20.0);
    const double lum = 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    EXPECT_GT(lum, prev) << i;
    prev = lum;
  }
  ImageF res(2, 1, 1, 0.0f);
  res.at(1, 0) = 5.0f;  // above max -> clamped to the top colour
  const ImageRGB8 hm = heatMap(res, 0.25);
  EXPECT_EQ(hm.at(0, 0, 0), heatColor(0)[0]);
  EXPECT_EQ(hm.at(1, 0, 2), heatColor(1)[2]);
}

TEST(Plots, LinePlotRisesLeftToRight) {
  std::vector<double> x, y;
  for (int i = 0; i < 50; ++i) { x.push_back(i); y.push_back(20 + 0.2 * i); }
  LinePlotOptions o;
  o.title = "PSNR";
  const ImageRGB8 im = linePlot(x, y, o);
  int leftmost = im.width(), rightmost = -1, y_left = 0, y_right = 0;
  for (int yy = 0; yy < im.height(); ++yy)
    for (int xx = 0; xx < im.width(); ++xx)
      if (im.at(xx, yy, 0) == o.color[0] && im.at(xx, yy, 1) == o.color[1] && im.at(xx, yy, 2) == o.color[2]) {
        if (xx < leftmost) { leftmost = xx; y_left = yy; }
        if (xx > rightmost) { rightmost = xx; y_right = yy; }
      }
  ASSERT_GT(rightmost, leftmost + o.width / 2);
  EXPECT_LT(y_right, y_left - o.height / 4);  // image y grows downwards
}

TEST(Plots, TopDownUsesTheGroundPlaneAndOverlaysIdenticalPaths) {
  // A circle in the x-z plane (y is "up" here): the PCA view must show a circle, not a line.
  std::vector<Eigen::Vector3d> gt, est;
  for (int i = 0; i <= 100; ++i) {
    const double t = 2 * M_PI * i / 100;
    gt.emplace_back(std::cos(t), 0.01 * std::sin(5 * t), std::sin(t));
    est.emplace_back(1.2 * std::cos(t), 0.0, 1.2 * std::sin(t));
  }
  const Rgb kGt = {31, 119, 180}, kEst = {255, 127, 14};
  const ImageRGB8 im = topDownPlot(est, gt, "TRAJ", 400);
  int x0 = 400, x1 = -1, y0 = 400, y1 = -1;
  for (int yy = 0; yy < 360; ++yy)  // above the legend
    for (int xx = 0; xx < 400; ++xx)
      if (im.at(xx, yy, 0) == kEst[0] && im.at(xx, yy, 1) == kEst[1] && im.at(xx, yy, 2) == kEst[2]) {
        x0 = std::min(x0, xx); x1 = std::max(x1, xx); y0 = std::min(y0, yy); y1 = std::max(y1, yy);
      }
  ASSERT_GT(x1, x0);
  const double aspect = static_cast<double>(x1 - x0) / std::max(1, y1 - y0);
  EXPECT_NEAR(aspect, 1.0, 0.05);
  EXPECT_GT(countColor(im, kGt), 200);  // the smaller ground-truth circle is visible too
  // Identical trajectories: the estimate covers the ground truth (only its legend swatch remains).
  const ImageRGB8 same = topDownPlot(gt, gt, "TRAJ", 400);
  EXPECT_EQ(countColor(same, kGt), 13 * 7);
}

TEST(Plots, ConcatenationKeepsPixels) {
  ImageRGB8 a(3, 2, 3, 10), b(4, 5, 3, 20);
  const ImageRGB8 h = hconcat({a, b}, 2, {0, 0, 0});
  EXPECT_EQ(h.width(), 9);
  EXPECT_EQ(h.height(), 5);
  EXPECT_EQ(h.at(0, 0, 0), 10);
  EXPECT_EQ(h.at(3, 0, 0), 0);
  EXPECT_EQ(h.at(5, 4, 0), 20);
  EXPECT_EQ(h.at(0, 4, 0), 0);  // below the shorter image: gap colour
  const ImageRGB8 v = vconcat({a, b}, 1);
  EXPECT_EQ(v.height(), 8);
  EXPECT_EQ(v.at(0, 3, 1), 20);
}
