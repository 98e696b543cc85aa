// The CUDA forward's tile cull (cuda_rasterizer/tile_cull.h) against every pixel of the tile: a tile it leaves
// out must be one where each pixel's rule-8 alpha, evaluated as the render kernels do (float power in their
// operation order, the correctly rounded exponential the kernels take near kAlphaMin), is below kAlphaMin; and
// it must leave out nearly every tile that is clearly below (else it saves nothing).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "cuda_rasterizer/rasterizer.h"
#include "cuda_rasterizer/tile_cull.h"

namespace geogs::raster {
namespace {

constexpr int kTile = 16;

struct Splat {
  float u, v, A, B, C, opacity;
};

/// Largest alpha (before the kAlphaMax clamp) over the tile's pixels, as the kernels compute it.
float maxPixelAlpha(const Splat& s, int x0, int y0) {
  float best = 0.f;
  for (int py = y0; py < y0 + kTile; ++py)
    for (int px = x0; px < x0 + kTile; ++px) {
      const float dx = s.u - static_cast<float>(px), dy = s.v - static_cast<float>(py);
      const float q = s.A * dx * dx + s.C * dy * dy;
      const float power = -0.5f * q - s.B * dx * dy;
      if (power > 0.f) continue;
      best = std::max(best, s.opacity * static_cast<float>(std::exp(static_cast<double>(power))));
    }
  return best;
}

/// A 2D Gaussian of screen sigmas (s1, s2) at angle theta, with the rasterizer's 0.3 px^2 low-pass dilation:
/// its conic is the inverse of that covariance.
Splat makeSplat(float u, float v, double s1, double s2, double theta, float opacity) {
  const double c = std::cos(theta), s = std::sin(theta);
  const double a = c * c * s1 * s1 + s * s * s2 * s2 + 0.3, b = c * s * (s1 * s1 - s2 * s2),
               d = s * s * s1 * s1 + c * c * s2 * s2 + 0.3;
  const double det = a * d - b * b;
  return {u, v, static_cast<float>(d / det), static_cast<float>(-b / det), static_cast<float>(a / det), opacity};
}

TEST(TileCull, NeverLeavesOutATileAPixelBlendsAndLeavesOutNearlyAllClearlyBelow) {
  std::mt19937 rng(20261224);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int64_t culled = 0, unsound = 0, clearly_below = 0, clearly_below_culled = 0, near_threshold = 0;
  const int64_t kCases = 200000;
  for (int64_t k = 0; k < kCases; ++k) {
    // Sigmas log-uniform 0.3-300 px, anisotropy up to 1000:1 (thin splats cancel the most), any angle,
    // opacities 1/255-1 log-uniform, means up to 150 px from the tile.
    const double s1 = 0.3 * std::pow(1000.0, U(rng)), s2 = s1 / std::pow(1000.0, U(rng));
    const float opacity = static_cast<float>(std::pow(255.0, -U(rng)));
    const float u = static_cast<float>(8.0 + (U(rng) - 0.5) * 300.0), v = static_cast<float>(8.0 + (U(rng) - 0.5) * 300.0);
    const Splat s = makeSplat(u, v, s1, s2, U(rng) * M_PI, opacity);
    const bool cull = tileBelowAlphaMin(s.u, s.v, s.A, s.B, s.C, s.opacity, 0, 0, kTile);
    const float alpha = maxPixelAlpha(s, 0, 0);
    culled += cull;
    if (cull && !(alpha < kAlphaMin)) {
      if (++unsound <= 5)
        std::printf("left out but blended: u %.3f v %.3f conic (%g, %g, %g) opacity %g, max alpha %.9g\n", s.u, s.v,
                    s.A, s.B, s.C, s.opacity, alpha);
    }
    if (alpha < 0.99f * kAlphaMin) {
      ++clearly_below;
      clearly_below_culled += cull;
    }
    near_threshold += std::fabs(alpha - kAlphaMin) < 0.02f * kAlphaMin;
  }
  std::printf("cases %lld: culled %lld, clearly below %lld (culled %.4f), within 2%% of kAlphaMin %lld\n",
              static_cast<long long>(kCases), static_cast<long long>(culled), static_cast<long long>(clearly_below),
              static_cast<double>(clearly_below_culled) / static_cast<double>(clearly_below),
              static_cast<long long>(near_threshold));
  EXPECT_EQ(unsound, 0);
  // The scene must exercise both sides and the border region, or the test says nothing.
  EXPECT_GT(clearly_below, kCases / 4);
  EXPECT_GT(kCases - clearly_below, kCases / 20);
  EXPECT_GT(near_threshold, 100);
  EXPECT_GE(static_cast<double>(clearly_below_culled) / static_cast<double>(clearly_below), 0.999);
}

TEST(TileCull, KeepsEveryTileThatOnePixelBlendsByAHair) {
  // The border case the margins exist for: opacity set so that the tile's brightest pixel has alpha
  // kAlphaMin (1 + 1e-5), i.e. that pixel blends it; thin splats at all angles (the quadratic's terms cancel).
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int tried = 0, kept = 0;
  for (int k = 0; k < 40000; ++k) {
    const double s1 = 1.0 * std::pow(300.0, U(rng)), s2 = s1 / std::pow(1000.0, U(rng));
    const float u = static_cast<float>(8.0 + (U(rng) - 0.5) * 300.0), v = static_cast<float>(8.0 + (U(rng) - 0.5) * 300.0);
    Splat s = makeSplat(u, v, s1, s2, U(rng) * M_PI, 1.f);
    const float g = maxPixelAlpha(s, 0, 0);
    if (!(g > 2.f * kAlphaMin) || g >= 1.f) continue;  // reachable with an opacity in (0, 0.5]
    s.opacity = kAlphaMin * (1.f + 1e-5f) / g;
    if (!(maxPixelAlpha(s, 0, 0) >= kAlphaMin)) continue;  // the float product fell below: not a blending case
    ++tried;
    kept += !tileBelowAlphaMin(s.u, s.v, s.A, s.B, s.C, s.opacity, 0, 0, kTile);
  }
  std::printf("border cases %d, kept %d\n", tried, kept);
  EXPECT_GT(tried, 1000);
  EXPECT_EQ(kept, tried);
}

TEST(TileCull, RectangleMinimumMatchesADenseSearch) {
  // The closed form (interior zero, else the clamped edge minima) against a 401 x 401 grid over the
  // rectangle, for thin and round conics: never above the grid's minimum, and within its resolution of it.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  for (int k = 0; k < 300; ++k) {
    const double s1 = 0.5 * std::pow(200.0, U(rng)), s2 = s1 / std::pow(100.0, U(rng));
    const Splat s = makeSplat(0.f, 0.f, s1, s2, U(rng) * M_PI, 1.f);
    const float dx0 = static_cast<float>((U(rng) - 0.5) * 100.0), dy0 = static_cast<float>((U(rng) - 0.5) * 100.0);
    const float dx1 = dx0 + 15.f, dy1 = dy0 + 15.f;
    const float q = minQuadraticOverRect(s.A, s.B, s.C, dx0, dx1, dy0, dy1);
    double grid = 1e30, slope = 0;
    for (int i = 0; i <= 400; ++i)
      for (int j = 0; j <= 400; ++j) {
        const double x = dx0 + 15.0 * i / 400, y = dy0 + 15.0 * j / 400;
        grid = std::min(grid, s.A * x * x + 2.0 * s.B * x * y + s.C * y * y);
        slope = std::max(slope, std::abs(2.0 * (s.A * x + s.B * y)) + std::abs(2.0 * (s.B * x + s.C * y)));
      }
    ASSERT_LE(q, grid + 1e-6 * std::max(1.0, grid)) << "case " << k;
    // A grid point is within 15/400/2 per axis of the continuous minimiser.
    EXPECT_GE(q, grid - slope * 15.0 / 800.0 - 1e-3 * std::max(1.0, grid)) << "case " << k;
  }
}

}  // namespace
}  // namespace geogs::raster
