// Forward rules of the CPU rasterizer against closed forms and an independent per-pixel reference,
// culling, tiling invariances, float/double agreement, determinism and input validation.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "tests/support/input_error.h"
#include "core/error.h"
#include "cuda_rasterizer/cpu/raster_math.h"
#include "raster_test_util.h"

namespace geogs::raster::test {
namespace {

using ::testing::HasSubstr;

constexpr double kC0 = 0.28209479177387814;  // Y_0^0 = 1 / (2 sqrt(pi))

/// Colour of a Gaussian whose SH has only a DC term.
double dcColour(double dc) { return std::max(0.0, kC0 * dc + 0.5); }

CameraParams centredCamera() { return makeCamera(64, 48, 60.f, 60.f, 32.f, 24.f); }

// -------------------------------------------------------------------------------------------
// Closed forms at the centre pixel (d = 0, so G = 1 and alpha = min(0.99, opacity)).
// -------------------------------------------------------------------------------------------
template <typename T>
class RasterCpuClosedForm : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(RasterCpuClosedForm, Scalars);

TYPED_TEST(RasterCpuClosedForm, SingleGaussianCentrePixelIsAlphaColourPlusBackground) {
  using T = TypeParam;
  const CameraParams cam = centredCamera();
  RasterSettings st;
  st.background[0] = 0.1f, st.background[1] = 0.6f, st.background[2] = 0.3f;
  Scene<T> s;
  s.add(0, 0, 2, T(0.1), T(0.05), T(0.08), T(0.8), T(0.1), T(-0.3), T(0.2), T(0.7), T(0.9), T(-0.4), T(1.5));
  const Render<T> r = render(cam, st, s);
  const double a = 0.7, tol = std::is_same<T, float>::value ? 1e-6 : 1e-12;
  const double c[3] = {dcColour(0.9), dcColour(-0.4), dcColour(1.5)};
  for (int ch = 0; ch < 3; ++ch)
    EXPECT_NEAR(r.at(ch, 32, 24), a * c[ch] + (1 - a) * st.background[ch], tol) << ch;
  EXPECT_NEAR(r.depthAt(32, 24), 2.0 * a, tol);  // depth = z * alpha (not normalised)
  EXPECT_NEAR(r.alphaAt(32, 24), a, tol);
  EXPECT_GT(r.radii[0], 0);
}

TYPED_TEST(RasterCpuClosedForm, TwoOverlappingGaussiansCompositeFrontToBack) {
  using T = TypeParam;
  const CameraParams cam = centredCamera();
  RasterSettings st;
  st.background[0] = 0.25f, st.background[1] = 0.5f, st.background[2] = 0.75f;
  Scene<T> s;
  // Index 0 is the FAR one: the per-tile depth sort, not the input order, must decide.
  s.add(0, 0, 3, T(0.2), T(0.2), T(0.2), 1, 0, 0, 0, T(0.6), T(1.2), T(-1.0), T(0.2));
  s.add(0, 0, 2, T(0.1), T(0.1), T(0.1), 1, 0, 0, 0, T(0.45), T(-0.5), T(1.3), T(0.6));
  const Render<T> r = render(cam, st, s);
  const double a1 = 0.45, a2 = 0.6;  // near, far
  const double c1[3] = {dcColour(-0.5), dcColour(1.3), dcColour(0.6)};
  const double c2[3] = {dcColour(1.2), dcColour(-1.0), dcColour(0.2)};
  const double tol = std::is_same<T, float>::value ? 1e-6 : 1e-12;
  for (int ch = 0; ch < 3; ++ch)
    EXPECT_NEAR(r.at(ch, 32, 24),
                c1[ch] * a1 + c2[ch] * a2 * (1 - a1) + (1 - a1) * (1 - a2) * st.background[ch], tol);
  EXPECT_NEAR(r.depthAt(32, 24), 2.0 * a1 + 3.0 * a2 * (1 - a1), tol);
  EXPECT_NEAR(r.alphaAt(32, 24), 1 - (1 - a1) * (1 - a2), tol);
}

TYPED_TEST(RasterCpuClosedForm, EqualDepthsAreOrderedByIndex) {
  using T = TypeParam;
  const CameraParams cam = centredCamera();
  const RasterSettings st;
  Scene<T> s;
  s.add(0, 0, 2, T(0.1), T(0.1), T(0.1), 1, 0, 0, 0, T(0.8), T(1.5), T(1.5), T(1.5));     // white-ish
  s.add(0, 0, 2, T(0.1), T(0.1), T(0.1), 1, 0, 0, 0, T(0.5), T(-1.7), T(-1.7), T(-1.7));  // black
  const Render<T> r = render(cam, st, s);
  const double c0 = dcColour(1.5), c1 = dcColour(-1.7);
  EXPECT_NEAR(r.at(0, 32, 24), c0 * 0.8 + c1 * 0.5 * 0.2, 1e-6);
  std::swap(s.opacities[0], s.opacities[1]);  // swapping the data swaps the order of blending too
  for (int k = 0; k < 3; ++k) std::swap(s.sh[k], s.sh[3 + k]);
  const Render<T> r2 = render(cam, st, s);
  EXPECT_NEAR(r2.at(0, 32, 24), c1 * 0.5 + c0 * 0.8 * 0.5, 1e-6);
}

TYPED_TEST(RasterCpuClosedForm, EarlyTerminationDropsTheGaussianThatWouldPassTheThreshold) {
  using T = TypeParam;
  const CameraParams cam = centredCamera();
  RasterSettings st;
  st.background[1] = 1.0f;
  Scene<T> s;
  const double dc[4] = {1.0, -0.5, 0.3, 1.7};
  for (int k = 0; k < 4; ++k)
    s.add(0, 0, T(1 + k), T(0.05 * (k + 1)), T(0.05 * (k + 1)), T(0.05 * (k + 1)), 1, 0, 0, 0, T(0.95),
          T(dc[k]), T(dc[k]), T(dc[k]));
  const Render<T> r = render(cam, st, s);
  // T after three layers = 0.05^3 = 1.25e-4 >= 1e-4; the fourth would leave 6.25e-6 < 1e-4: stop.
  double expect = 0, trans = 1, depth = 0;
  for (int k = 0; k < 3; ++k) {
    expect += dcColour(dc[k]) * 0.95 * trans;
    depth += (1 + k) * 0.95 * trans;
    trans *= 0.05;
  }
  const double tol = std::is_same<T, float>::value ? 1e-6 : 1e-12;
  EXPECT_NEAR(r.at(0, 32, 24), expect, tol);
  EXPECT_NEAR(r.at(1, 32, 24), expect + trans * 1.0, tol);  // background still seen through T = 1.25e-4
  EXPECT_NEAR(r.depthAt(32, 24), depth, tol);
  EXPECT_NEAR(r.alphaAt(32, 24), 1 - trans, tol);
}

TYPED_TEST(RasterCpuClosedForm, AlphaIsClampedTo099) {
  using T = TypeParam;
  const CameraParams cam = centredCamera();
  const RasterSettings st;
  Scene<T> s;
  s.add(0, 0, 2, T(0.1), T(0.1), T(0.1), 1, 0, 0, 0, T(1.0), T(0.5), T(0.5), T(0.5));
  const Render<T> r = render(cam, st, s);
  EXPECT_NEAR(r.alphaAt(32, 24), 0.99, 1e-6);
  EXPECT_NEAR(r.at(0, 32, 24), 0.99 * dcColour(0.5), 1e-6);
}

// Rule 5 for an isotropic Gaussian on the optical axis: the 2D covariance is
// (f s / z)^2 I + 0.3 I, so radius = ceil(sqrt(f^2 s^2 / z^2 + 0.3) * min(3, sqrt(2 ln(255 o)))).
TEST(RasterCpuRadius, OpacityAwareRadiusMatchesClosedForm) {
  const CameraParams cam = makeCamera(160, 120, 70.f, 90.f, 80.f, 60.f);
  const RasterSettings st;
  const double s = 0.05, z = 1.5;
  for (double o : {0.9, 0.36, 0.2, 0.05, 0.01}) {
    Scene<double> sc;
    sc.add(0, 0, z, s, s, s, 1, 0, 0, 0, o, 0, 0, 0);
    const Render<double> r = render(cam, st, sc);
    const double lambda = 90.0 * 90.0 * s * s / (z * z) + 0.3;
    const double expect = std::ceil(std::sqrt(lambda) * std::min(3.0, std::sqrt(2 * std::log(255 * o))));
    EXPECT_EQ(r.radii[0], static_cast<int>(expect)) << "opacity " << o;
  }
  Scene<double> faint;
  faint.add(0, 0, z, s, s, s, 1, 0, 0, 0, 0.9 / 255, 0, 0, 0);  // peak alpha below 1/255
  EXPECT_EQ(render(cam, st, faint).radii[0], 0);
}

// -------------------------------------------------------------------------------------------
// Every pixel of a single anisotropic Gaussian straddling a tile corner against an independent
// evaluation of Kerbl et al. 2023 Eqs. 5-6 written with Eigen's quaternion and matrix inverse.
// -------------------------------------------------------------------------------------------
struct ReferenceSplat {
  double u, v, z, alpha_scale;
  Eigen::Matrix2d conic;
  double alphaAt(double px, double py) const {
    const Eigen::Vector2d d(u - px, v - py);
    return std::min(0.99, alpha_scale * std::exp(-0.5 * d.dot(conic * d)));
  }
};

ReferenceSplat referenceSplat(const CameraParams& cam, const Eigen::Vector3d& mean, const Eigen::Vector3d& scale,
                              const Eigen::Quaterniond& q, double opacity) {
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R(i, j) = cam.T_cam_world[4 * i + j];
    t[i] = cam.T_cam_world[4 * i + 3];
  }
  const Eigen::Vector3d pc = R * mean + t;
  const Eigen::Matrix3d Rq = q.normalized().toRotationMatrix();
  const Eigen::Matrix3d Sigma = Rq * scale.cwiseAbs2().asDiagonal() * Rq.transpose();
  Eigen::Matrix<double, 2, 3> J;
  J << cam.fx / pc.z(), 0, -cam.fx * pc.x() / (pc.z() * pc.z()), 0, cam.fy / pc.z(),
      -cam.fy * pc.y() / (pc.z() * pc.z());
  Eigen::Matrix2d cov = J * R * Sigma * R.transpose() * J.transpose();
  // The contract's low-pass constant is the float 0.3f (what the CUDA kernels add), also in double.
  cov += static_cast<double>(kLowPass) * Eigen::Matrix2d::Identity();
  return {cam.fx * pc.x() / pc.z() + cam.cx, cam.fy * pc.y() / pc.z() + cam.cy, pc.z(), opacity, cov.inverse()};
}

TEST(RasterCpuReference, SingleGaussianAcrossTileCornerMatchesIndependentEvaluationEverywhere) {
  CameraParams cam = makeCamera(96, 80, 55.f, 50.f, 46.7f, 38.4f);
  setPose(&cam, 1.0, 0.4, -0.3, 0.25, 0.05, 0.1, -0.2);
  RasterSettings st;
  st.background[0] = 0.3f, st.background[1] = 0.2f, st.background[2] = 0.1f;
  // Mean placed (in camera frame) to project near the corner (16, 16) shared by four tiles.
  const double z = 2.5, u = 16.4, v = 15.7;
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R(i, j) = cam.T_cam_world[4 * i + j];
    t[i] = cam.T_cam_world[4 * i + 3];
  }
  const Eigen::Vector3d pc((u - cam.cx) * z / cam.fx, (v - cam.cy) * z / cam.fy, z);
  const Eigen::Vector3d mean = R.transpose() * (pc - t);
  const Eigen::Vector3d scale(0.48, 0.15, 0.27);  // major sigma ~10 px: reaches beyond its 3x3 tiles
  const Eigen::Quaterniond q(0.7, 0.3, -0.5, 0.2);  // unnormalised on purpose
  for (double opacity : {0.3, 0.9}) {
    Scene<double> s;
    s.add(mean.x(), mean.y(), mean.z(), scale.x(), scale.y(), scale.z(), q.w(), q.x(), q.y(), q.z(), opacity,
          0.7, -0.2, 1.1);
    const Render<double> r = render(cam, st, s);
    const ReferenceSplat ref = referenceSplat(cam, mean, scale, q, opacity);
    ASSERT_NEAR(ref.u, u, 1e-5);
    const double c[3] = {dcColour(0.7), dcColour(-0.2), dcColour(1.1)};
    int lit = 0, tiles_touched = 0;
    bool tile_lit[4] = {false, false, false, false};
    for (int py = 0; py < cam.height; ++py)
      for (int px = 0; px < cam.width; ++px) {
        // With opacity 0.3 the opacity-aware radius bounds every pixel with alpha >= 1/255, so
        // the image is exactly the per-pixel formula. With 0.9 the 3-sigma cap applies: pixels of
        // the covered tiles (rule 6, recomputed here from the returned radius) follow the
        // formula even beyond the radius, all other pixels are background.
        const double rad = r.radii[0];
        const bool covered = px / 16 >= std::floor((ref.u - rad) / 16) && px / 16 < std::floor((ref.u + rad + 16) / 16) &&
                             py / 16 >= std::floor((ref.v - rad) / 16) && py / 16 < std::floor((ref.v + rad + 16) / 16);
        double a = covered ? ref.alphaAt(px, py) : 0.0;
        if (a < static_cast<double>(kAlphaMin)) a = 0;
        for (int ch = 0; ch < 3; ++ch)
          ASSERT_NEAR(r.at(ch, px, py), a * c[ch] + (1 - a) * st.background[ch], 1e-9)
              << "pixel " << px << "," << py << " opacity " << opacity;
        ASSERT_NEAR(r.alphaAt(px, py), a, 1e-12);
        ASSERT_NEAR(r.depthAt(px, py), a * ref.z, 1e-9);
        if (a > 0) {
          ++lit;
          if (px < 32 && py < 32) tile_lit[(px / 16) + 2 * (py / 16)] = true;
        }
      }
    for (bool b : tile_lit) tiles_touched += b;
    EXPECT_EQ(tiles_touched, 4) << "the splat must straddle the tile corner";
    EXPECT_GT(lit, 50);

  }
}

// Rule 5/6 with an opaque Gaussian: its radius is the 3-sigma cap, and pixels between 3 and
// 3.33 sigma (alpha still >= 1/255) are drawn inside the covered tiles and cut beyond them.
TEST(RasterCpuReference, ThreeSigmaCapCutsExactlyAtTheCoveredTiles) {
  // The mean sits on the optical axis (x = y = 0), so J has no off-diagonal term and the 2D
  // covariance is exactly diag((f s / z)^2) + 0.3; the off-centre principal point puts it at u = 16.4.
  const CameraParams cam = makeCamera(96, 64, 60.f, 60.f, 16.4f, 32.f);
  const double z = 2, u = static_cast<double>(16.4f);
  // sigma_x = 10.2 px (radius ceil(30.6) = 31): tiles x in [floor(-14.6/16), floor(63.4/16)) = [0, 3),
  // so pixels 48.. are cut although alpha stays >= 1/255 up to u + 3.33 sigma = 50.4.
  const double sx = std::sqrt(10.2 * 10.2 - static_cast<double>(kLowPass)) * z / 60, sy = 0.1;
  Scene<double> s;
  s.add(0, 0, z, sx, sy, 0.1, 1, 0, 0, 0, 1.0, 0.5, 0.5, 0.5);
  const Render<double> r = render(cam, RasterSettings(), s);
  ASSERT_EQ(r.radii[0], 31);
  const double G47 = std::exp(-0.5 * (47 - u) * (47 - u) / (10.2 * 10.2));
  const double G48 = std::exp(-0.5 * (48 - u) * (48 - u) / (10.2 * 10.2));
  ASSERT_GT(G48, static_cast<double>(kAlphaMin));  // would be visible without the cut
  EXPECT_NEAR(r.alphaAt(47, 32), G47, 1e-9);       // beyond the radius (30.6 px) but in a covered tile
  EXPECT_EQ(r.alphaAt(48, 32), 0.0);               // first pixel of the uncovered tile
}

// -------------------------------------------------------------------------------------------
// Principal point: an integer shift of (cx, cy) shifts the image by exactly that many pixels.
// -------------------------------------------------------------------------------------------
void expectShifted(const Render<double>& a, const Render<double>& b, int dx, int dy, double tol) {
  int compared = 0;
  for (int y = 0; y < a.H; ++y)
    for (int x = 0; x < a.W; ++x) {
      const int xs = x + dx, ys = y + dy;
      if (xs < 0 || ys < 0 || xs >= a.W || ys >= a.H) continue;
      for (int ch = 0; ch < 3; ++ch) ASSERT_NEAR(a.at(ch, x, y), b.at(ch, xs, ys), tol) << x << "," << y;
      ASSERT_NEAR(a.depthAt(x, y), b.depthAt(xs, ys), tol);
      ++compared;
    }
  EXPECT_GT(compared, a.W * a.H / 2);
}

TEST(RasterCpuPrincipalPoint, ArbitraryIntegerShiftMovesTheImageRigidly) {
  // Low opacities: every visible pixel is inside the opacity-aware radius, so the tile grid
  // (which does not move) cannot change the image, and a 5 x 3 px shift must be exact.
  const CameraParams cam = makeCamera(80, 64, 70.f, 70.f, 30.f, 28.f);
  const Scene<double> s = randomScene(3u, 60, 1, cam, 2.0, 5.0, 0.03, 0.2, 0.1, 0.34);
  RasterSettings st;
  st.background[2] = 0.5f;
  CameraParams shifted = cam;
  shifted.cx += 5, shifted.cy += 3;
  expectShifted(render(cam, st, s), render(shifted, st, s), 5, 3, 1e-12);
}

TEST(RasterCpuPrincipalPoint, TileSizedShiftIsExactEvenWithTileCutoffs) {
  // Opaque Gaussians (3-sigma cap, tile-level cut-offs): shifting by one tile moves the tile
  // assignment along with the splats, so the image still shifts exactly.
  const CameraParams cam = makeCamera(80, 64, 70.f, 70.f, 30.f, 28.f);
  const Scene<double> s = randomScene(4u, 80, 1, cam, 2.0, 5.0, 0.03, 0.25, 0.5, 1.0);
  const RasterSettings st;
  CameraParams shifted = cam;
  shifted.cx += kTileSize, shifted.cy += kTileSize;
  expectShifted(render(cam, st, s), render(shifted, st, s), kTileSize, kTileSize, 1e-12);
}

TEST(RasterCpuPrincipalPoint, OffCentrePrincipalPointMovesTheSplat) {
  for (const float cx : {10.f, 50.f})
    for (const float cy : {7.f, 33.f}) {
      const CameraParams cam = makeCamera(64, 48, 60.f, 60.f, cx, cy);
      Scene<double> s;
      s.add(0, 0, 3, 0.05, 0.05, 0.05, 1, 0, 0, 0, 0.8, 1, 1, 1);  // on the optical axis
      const Render<double> r = render(cam, RasterSettings(), s);
      int best_x = -1, best_y = -1;
      double best = -1;
      for (int y = 0; y < r.H; ++y)
        for (int x = 0; x < r.W; ++x)
          if (r.alphaAt(x, y) > best) best = r.alphaAt(x, y), best_x = x, best_y = y;
      EXPECT_EQ(best_x, static_cast<int>(cx));
      EXPECT_EQ(best_y, static_cast<int>(cy));
      EXPECT_NEAR(best, 0.8, 1e-12);
    }
}

// -------------------------------------------------------------------------------------------
// Culling and empty scenes.
// -------------------------------------------------------------------------------------------
TEST(RasterCpuCulling, BehindNearFarAndOffImageGaussiansAreCulledAndGetZeroGradients) {
  CameraParams cam = centredCamera();
  cam.near_plane = 0.1f, cam.far_plane = 10.f;
  RasterSettings st;
  st.background[0] = 0.4f, st.background[1] = 0.1f, st.background[2] = 0.7f;
  Scene<double> s;
  s.add(0, 0, -2, 0.3, 0.3, 0.3, 1, 0, 0, 0, 0.9, 1, 1, 1);                  // behind the camera
  s.add(0, 0, 0.05, 0.01, 0.01, 0.01, 1, 0, 0, 0, 0.9, 1, 1, 1);             // in front of near
  s.add(0, 0, 12, 2, 2, 2, 1, 0, 0, 0, 0.9, 1, 1, 1);                        // beyond far
  s.add((-200 - 32) * 2.0 / 60, 0, 2, 0.05, 0.05, 0.05, 1, 0, 0, 0, 0.9, 1, 1, 1);  // u = -200
  s.add(0, (100 - 24) * 2.0 / 60, 2, 0.05, 0.05, 0.05, 1, 0, 0, 0, 0.9, 1, 1, 1);   // v = 100
  const Render<double> r = render(cam, st, s);
  for (int i = 0; i < s.size(); ++i) EXPECT_EQ(r.radii[i], 0) << i;
  for (int y = 0; y < r.H; ++y)
    for (int x = 0; x < r.W; ++x) {
      for (int ch = 0; ch < 3; ++ch) ASSERT_EQ(r.at(ch, x, y), static_cast<double>(st.background[ch]));
      ASSERT_EQ(r.alphaAt(x, y), 0.0);
      ASSERT_EQ(r.depthAt(x, y), 0.0);
    }
  const size_t HW = 64 * 48;
  const Grads<double> g = backward(cam, st, s, randomWeights(1, 3 * HW), randomWeights(2, HW), randomWeights(3, HW));
  for (const auto* v : {&g.means, &g.scales, &g.rotations, &g.opacities, &g.sh, &g.means2d})
    for (double x : *v) ASSERT_EQ(x, 0.0);
}

TEST(RasterCpuCulling, GaussianCentredOffImageStillRendersItsVisiblePart) {
  const CameraParams cam = centredCamera();
  Scene<double> s;
  s.add((-4 - 32) * 2.0 / 60, 0, 2, 0.2, 0.2, 0.2, 1, 0, 0, 0, 0.9, 1, 1, 1);  // u = -4, sigma = 6 px
  const Render<double> r = render(cam, RasterSettings(), s);
  EXPECT_GT(r.radii[0], 4);
  EXPECT_GT(r.alphaAt(0, 24), 0.5);
}

TEST(RasterCpuCulling, DegenerateGaussiansKeepOutputsAndGradientsFinite) {
  const CameraParams cam = centredCamera();
  for (const bool use_float : {false, true}) {
    Scene<double> s;
    s.add(0, 0, 2, 0, 0, 0, 1, 0, 0, 0, 0.5, 1, 1, 1);                    // zero scale: low-pass only
    s.add(0.1, 0, 3, 1e20, 1e20, 1e-20, 1, 0, 0, 0, 0.5, 1, 1, 1);        // astronomically large
    s.add(0, 0.1, 2, 0.1, 0.2, 0.3, 1e10, -3e10, 2e10, 1e10, 0.5, 1, 1, 1);  // huge raw quaternion
    s.add(50, 0, 0.0101, 0.5, 0.5, 0.5, 1, 0, 0, 0, 0.9, 1, 1, 1);        // just past near, far off-axis
    s.add(0, 0, 1e6, 1e5, 1e5, 1e5, 1, 0, 0, 0, 0.9, 1, 1, 1);            // far but not culled
    const size_t HW = 64 * 48;
    const std::vector<double> wc = randomWeights(1, 3 * HW), wd = randomWeights(2, HW), wa = randomWeights(3, HW);
    auto finite = [](const auto& v) {
      for (const auto x : v)
        if (!std::isfinite(x)) return false;
      return true;
    };
    if (use_float) {
      const Scene<float> sf = s.cast<float>();
      const Render<float> r = render(cam, RasterSettings(), sf);
      EXPECT_TRUE(finite(r.color) && finite(r.depth) && finite(r.alpha));
      const Grads<float> g = backward(cam, RasterSettings(), sf, std::vector<float>(wc.begin(), wc.end()),
                                      std::vector<float>(wd.begin(), wd.end()), std::vector<float>(wa.begin(), wa.end()));
      EXPECT_TRUE(finite(g.means) && finite(g.scales) && finite(g.rotations) && finite(g.opacities) && finite(g.sh));
    } else {
      const Render<double> r = render(cam, RasterSettings(), s);
      EXPECT_TRUE(finite(r.color) && finite(r.depth) && finite(r.alpha));
      const Grads<double> g = backward(cam, RasterSettings(), s, wc, wd, wa);
      EXPECT_TRUE(finite(g.means) && finite(g.scales) && finite(g.rotations) && finite(g.opacities) && finite(g.sh));
    }
  }
}

TEST(RasterCpuEmpty, EmptySceneIsBackgroundAndBackwardIsANoOp) {
  const CameraParams cam = centredCamera();
  RasterSettings st;
  st.background[0] = 0.9f, st.background[1] = 0.8f, st.background[2] = 0.7f;
  const Scene<double> s;
  const Render<double> r = render(cam, st, s);
  for (int y = 0; y < r.H; ++y)
    for (int x = 0; x < r.W; ++x)
      for (int ch = 0; ch < 3; ++ch) ASSERT_EQ(r.at(ch, x, y), static_cast<double>(st.background[ch]));
  const size_t HW = 64 * 48;
  const Grads<double> g = backward(cam, st, s, randomWeights(1, 3 * HW), {}, {});
  EXPECT_TRUE(g.means.empty());
}

// -------------------------------------------------------------------------------------------
// SH basis: orthonormal over the sphere (independent of the sign convention), and the rendered
// colour uses the world direction camera-centre -> mean.
// -------------------------------------------------------------------------------------------
TEST(RasterCpuShBasis, IsOrthonormalOverTheSphere) {
  // Fibonacci-sphere quadrature, 40000 equal-area points: error ~1e-4 for degree <= 6 products.
  const int kPoints = 40000;
  double gram[16][16] = {};
  for (int n = 0; n < kPoints; ++n) {
    const double zc = 1 - (2.0 * n + 1) / kPoints, rad = std::sqrt(1 - zc * zc);
    const double phi = n * M_PI * (3 - std::sqrt(5.0));
    const Eigen::Vector3d d(rad * std::cos(phi), rad * std::sin(phi), zc);
    double Y[16];
    detail::shBasis<double>(3, d, Y, nullptr);
    for (int j = 0; j < 16; ++j)
      for (int k = 0; k < 16; ++k) gram[j][k] += Y[j] * Y[k] * 4 * M_PI / kPoints;
  }
  for (int j = 0; j < 16; ++j)
    for (int k = 0; k < 16; ++k) EXPECT_NEAR(gram[j][k], j == k ? 1.0 : 0.0, 2e-3) << j << "," << k;
}

TEST(RasterCpuShBasis, RenderedColourUsesTheWorldViewingDirection) {
  CameraParams cam = centredCamera();
  setPose(&cam, 0.2, 1.0, -0.4, 0.9, 0.3, -0.1, 0.5);
  RasterSettings st;
  st.sh_degree = 3;
  st.sh_coeffs = 16;
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R(i, j) = cam.T_cam_world[4 * i + j];
    t[i] = cam.T_cam_world[4 * i + 3];
  }
  const Eigen::Vector3d mean = R.transpose() * (Eigen::Vector3d(0, 0, 2) - t);  // centre pixel
  Scene<double> s;
  s.K = 16;
  s.add(mean.x(), mean.y(), mean.z(), 0.1, 0.1, 0.1, 1, 0, 0, 0, 0.5, 0.4, 0.4, 0.4);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(-0.3, 0.3);
  for (size_t k = 3; k < s.sh.size(); ++k) s.sh[k] = U(rng);
  const Render<double> r = render(cam, st, s);
  const Eigen::Vector3d campos = -R.transpose() * t;
  const Eigen::Vector3d dir = (mean - campos).normalized();
  // Closed forms of a few basis functions in (x, y, z) (3DGS sign convention) instead of shBasis.
  const double x = dir.x(), y = dir.y(), z = dir.z();
  const double Yref[16] = {0.28209479177387814, -0.4886025119029199 * y, 0.4886025119029199 * z,
                           -0.4886025119029199 * x, 1.0925484305920792 * x * y, -1.0925484305920792 * y * z,
                           0.31539156525252005 * (3 * z * z - 1), -1.0925484305920792 * x * z,
                           0.5462742152960396 * (x * x - y * y), -0.5900435899266435 * y * (3 * x * x - y * y),
                           2.890611442640554 * x * y * z, -0.4570457994644658 * y * (5 * z * z - 1),
                           0.3731763325901154 * z * (5 * z * z - 3), -0.4570457994644658 * x * (5 * z * z - 1),
                           1.445305721320277 * z * (x * x - y * y), -0.5900435899266435 * x * (x * x - 3 * y * y)};
  for (int ch = 0; ch < 3; ++ch) {
    double c = 0.5;
    for (int k = 0; k < 16; ++k) c += Yref[k] * s.sh[3 * k + ch];
    EXPECT_NEAR(r.at(ch, 32, 24), 0.5 * std::max(0.0, c), 1e-12) << ch;
  }
}

// -------------------------------------------------------------------------------------------
// float vs double; thread-count independence.
// -------------------------------------------------------------------------------------------
double cosine(const std::vector<double>& a, const std::vector<double>& b, double* rel_norm_diff) {
  double ab = 0, aa = 0, bb = 0;
  for (size_t k = 0; k < a.size(); ++k) ab += a[k] * b[k], aa += a[k] * a[k], bb += b[k] * b[k];
  *rel_norm_diff = std::fabs(std::sqrt(aa) - std::sqrt(bb)) / std::sqrt(bb);
  return ab / std::sqrt(aa * bb);
}

TEST(RasterCpuPrecision, FloatAgreesWithDouble) {
  CameraParams cam = makeCamera(96, 80, 85.f, 80.f, 47.f, 41.f);
  RasterSettings st;
  st.sh_degree = 3;
  st.sh_coeffs = 16;
  st.background[0] = 0.3f;
  const Scene<double> sd = randomScene(21u, 400, 16, cam, 1.5, 6.0, 0.02, 0.3, 0.05, 0.99);
  const Scene<float> sf = sd.cast<float>();
  const Render<double> rd = render(cam, st, sd);
  const Render<float> rf = render(cam, st, sf);
  double max_diff = 0;
  for (size_t k = 0; k < rd.color.size(); ++k) max_diff = std::max(max_diff, std::fabs(rd.color[k] - rf.color[k]));
  for (size_t k = 0; k < rd.alpha.size(); ++k) max_diff = std::max(max_diff, std::fabs(rd.alpha[k] - rf.alpha[k]));
  EXPECT_LT(max_diff, 1e-4);
  EXPECT_EQ(rd.radii, rf.radii);
  const size_t HW = static_cast<size_t>(cam.width) * cam.height;
  const std::vector<double> wc = randomWeights(1, 3 * HW), wd = randomWeights(2, HW), wa = randomWeights(3, HW);
  const Grads<double> gd = backward(cam, st, sd, wc, wd, wa);
  const Grads<float> gf = backward(cam, st, sf, std::vector<float>(wc.begin(), wc.end()),
                                   std::vector<float>(wd.begin(), wd.end()), std::vector<float>(wa.begin(), wa.end()));
  auto toD = [](const std::vector<float>& v) { return std::vector<double>(v.begin(), v.end()); };
  const std::pair<const char*, std::pair<const std::vector<double>*, std::vector<double>>> pairs[] = {
      {"means", {&gd.means, toD(gf.means)}},         {"scales", {&gd.scales, toD(gf.scales)}},
      {"rotations", {&gd.rotations, toD(gf.rotations)}}, {"opacities", {&gd.opacities, toD(gf.opacities)}},
      {"sh", {&gd.sh, toD(gf.sh)}},                  {"means2d", {&gd.means2d, toD(gf.means2d)}}};
  for (const auto& [name, p] : pairs) {
    double rel = 0;
    EXPECT_GT(cosine(p.second, *p.first, &rel), 0.9999) << name;
    EXPECT_LT(rel, 1e-3) << name;
  }
}

#ifdef _OPENMP
TEST(RasterCpuDeterminism, BackwardIsBitwiseIndependentOfThreadCount) {
  // Large enough (N >= 4096, thousands of tile pairs) for every loop to actually run threaded.
  const CameraParams cam = makeCamera(160, 128, 140.f, 130.f, 79.f, 66.f);
  RasterSettings st;
  st.sh_degree = 2;
  st.sh_coeffs = 9;
  const Scene<double> s = randomScene(31u, 6000, 9, cam, 1.5, 6.0, 0.01, 0.1, 0.05, 0.99);
  const size_t HW = static_cast<size_t>(cam.width) * cam.height;
  const std::vector<double> wc = randomWeights(1, 3 * HW), wd = randomWeights(2, HW);
  const int keep = omp_get_max_threads();
  omp_set_num_threads(1);
  const Grads<double> g1 = backward(cam, st, s, wc, wd, {});
  omp_set_num_threads(3);
  const Grads<double> g3 = backward(cam, st, s, wc, wd, {});
  omp_set_num_threads(keep);
  EXPECT_EQ(g1.means, g3.means);
  EXPECT_EQ(g1.scales, g3.scales);
  EXPECT_EQ(g1.rotations, g3.rotations);
  EXPECT_EQ(g1.opacities, g3.opacities);
  EXPECT_EQ(g1.sh, g3.sh);
}
#endif

// -------------------------------------------------------------------------------------------
// Input validation.
// -------------------------------------------------------------------------------------------
using geogs::test::inputErrorOf;

TEST(RasterCpuValidation, BadInputsNameTheFieldAndValue) {
  const CameraParams cam = centredCamera();
  const RasterSettings st;
  Scene<double> s;
  s.add(0, 0, 2, 0.1, 0.1, 0.1, 1, 0, 0, 0, 0.5, 1, 1, 1);
  s.add(0, 0, 2, 0.1, 0.1, 0.1, 1, 0, 0, 0, 0.5, 1, 1, 1);
  {
    Scene<double> b = s;
    b.means[4] = std::nan("");
    EXPECT_THAT(inputErrorOf([&] { render(cam, st, b); }), HasSubstr("Gaussian 1: means[1] = nan: must be finite"));
  }
  {
    Scene<double> b = s;
    b.opacities[0] = 1.5;
    EXPECT_THAT(inputErrorOf([&] { render(cam, st, b); }), HasSubstr("Gaussian 0: opacities = 1.5"));
  }
  {
    Scene<double> b = s;
    b.scales[2] = -0.1;
    EXPECT_THAT(inputErrorOf([&] { render(cam, st, b); }), HasSubstr("scales[2] = -0.1"));
  }
  {
    Scene<double> b = s;
    for (int k = 4; k < 8; ++k) b.rotations[k] = 0;
    EXPECT_THAT(inputErrorOf([&] { render(cam, st, b); }), HasSubstr("Gaussian 1: rotations: quaternion"));
  }
  {
    RasterSettings bad = st;
    bad.sh_degree = 2;  // needs 9 coefficient rows, 1 stored
    EXPECT_THAT(inputErrorOf([&] { render(cam, bad, s); }), HasSubstr("RasterSettings: sh_coeffs = 1"));
    bad.sh_degree = 4;
    EXPECT_THAT(inputErrorOf([&] { render(cam, bad, s); }), HasSubstr("RasterSettings: sh_degree = 4"));
  }
  {
    CameraParams bad = cam;
    bad.fx = 0;
    EXPECT_THAT(inputErrorOf([&] { render(bad, st, s); }), HasSubstr("CameraParams: fx = 0: must be finite and > 0"));
    bad = cam;
    bad.T_cam_world[0] = 2;
    EXPECT_THAT(inputErrorOf([&] { render(bad, st, s); }), HasSubstr("R orthonormal"));
    bad = cam;
    bad.far_plane = 0.001f;
    EXPECT_THAT(inputErrorOf([&] { render(bad, st, s); }), HasSubstr("far_plane = 0.001"));
  }
  {
    RenderOutputs<double> out;  // null colour buffer
    EXPECT_THAT(inputErrorOf([&] { forwardCpu<double>(cam, st, s.inputs(), out); }), HasSubstr("color must be non-null"));
  }
}

}  // namespace
}  // namespace geogs::raster::test
