// Finite-difference checks (double precision) of backwardCpu: every input (means, scales, raw
// quaternions, opacities, SH of every degree) against every output (colour, depth, alpha), on
// seeded random scenes chosen to be smooth: opacities below 0.35 so that the opacity-aware radius
// (not the 3-sigma cap, rasterizer.h rule 5) bounds every visible pixel and tile membership cannot
// change the image; no alpha clamp; no early termination; colours away from the 0 clamp except
// for one deliberately clamped channel. Separate scenes then exercise, one at a time, the
// non-smooth rules whose derivative rule 11 fixes: the Jacobian clamp, the 0.99 alpha clamp and
// early termination; and dL_dmeans2d is checked against a principal-point shift.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>

#include "raster_test_util.h"

namespace geogs::raster::test {
namespace {

enum class Output { kColor, kDepth, kAlpha, kAll };

const char* outputName(Output o) {
  switch (o) {
    case Output::kColor: return "color";
    case Output::kDepth: return "depth";
    case Output::kAlpha: return "alpha";
    default: return "all";
  }
}

/// Linear loss L = <wc, color> + <wd, depth> + <wa, alpha> over the selected outputs.
struct Loss {
  std::vector<double> wc, wd, wa;
  double operator()(const CameraParams& cam, const RasterSettings& st, const Scene<double>& s) const {
    const Render<double> r = render(cam, st, s);
    double L = 0;
    for (size_t k = 0; k < wc.size(); ++k) L += wc[k] * r.color[k];
    for (size_t k = 0; k < wd.size(); ++k) L += wd[k] * r.depth[k];
    for (size_t k = 0; k < wa.size(); ++k) L += wa[k] * r.alpha[k];
    return L;
  }
};

Loss makeLoss(const CameraParams& cam, Output o, uint32_t seed) {
  const size_t HW = static_cast<size_t>(cam.width) * cam.height;
  Loss L;
  L.wc = randomWeights(seed, 3 * HW);
  if (o != Output::kColor && o != Output::kAll) std::fill(L.wc.begin(), L.wc.end(), 0.0);
  if (o == Output::kDepth || o == Output::kAll) L.wd = randomWeights(seed + 1, HW);
  if (o == Output::kAlpha || o == Output::kAll) L.wa = randomWeights(seed + 2, HW);
  return L;
}

/// Central differences of every entry of one parameter array; compares with `analytic`.
void checkArray(const std::string& what, const CameraParams& cam, const RasterSettings& st, Scene<double> scene,
                std::vector<double> Scene<double>::*field, const std::vector<double>& analytic, const Loss& loss,
                bool expect_nonzero = true) {
  const double kEps = 1e-6;  // double: truncation ~eps^2, round-off ~1e-16 |L| / eps, both << tol
  std::vector<double>& p = scene.*field;
  ASSERT_EQ(p.size(), analytic.size()) << what;
  double max_abs = 0;
  int checked = 0;
  for (size_t k = 0; k < p.size(); ++k) {
    const double keep = p[k];
    p[k] = keep + kEps;
    const double lp = loss(cam, st, scene);
    p[k] = keep - kEps;
    const double lm = loss(cam, st, scene);
    p[k] = keep;
    const double numeric = (lp - lm) / (2 * kEps);
    max_abs = std::max(max_abs, std::fabs(numeric));
    EXPECT_NEAR(analytic[k], numeric, 1e-6 + 2e-5 * std::fabs(numeric)) << what << "[" << k << "]";
    ++checked;
  }
  EXPECT_EQ(checked, static_cast<int>(p.size()));
  if (expect_nonzero) {
    EXPECT_GT(max_abs, 1e-3) << what << ": gradient is trivially zero, test would be vacuous";
  }
}

/// Moves means generated in the camera frame to the world frame of `cam`'s pose.
void camToWorld(const CameraParams& cam, Scene<double>* s) {
  const float* m = cam.T_cam_world;
  for (int i = 0; i < s->size(); ++i) {
    double pc[3];
    for (int r = 0; r < 3; ++r) pc[r] = s->means[3 * i + r] - m[4 * r + 3];
    for (int c = 0; c < 3; ++c)  // R^T (p_cam - t)
      s->means[3 * i + c] = m[c] * pc[0] + m[4 + c] * pc[1] + m[8 + c] * pc[2];
  }
}

CameraParams testCamera() {
  CameraParams cam = makeCamera(45, 38, 52.f, 48.f, 21.3f, 19.6f);  // partial tiles, off-centre pp
  setPose(&cam, 0.3, -1.0, 0.2, 0.4, 0.1, -0.2, 0.3);
  return cam;
}

Scene<double> smoothScene(const CameraParams& cam, int sh_degree) {
  const int K = kMaxShCoeffs;  // store all 16 rows: rows above the active degree must get zero grads
  Scene<double> s = randomScene(7u + static_cast<uint32_t>(sh_degree), 10, K, cam, 2.0, 4.0, 0.05, 0.22, 0.12, 0.34);
  // One Gaussian with a clamped (negative pre-clamp) blue channel: its gradient must vanish.
  s.sh[(3 * static_cast<size_t>(K)) * 3 + 2] = -6.0;  // C0 * -6 + 0.5 = -1.19
  camToWorld(cam, &s);
  return s;
}

class RasterCpuGradientCheck : public ::testing::TestWithParam<std::tuple<int, Output>> {};

TEST_P(RasterCpuGradientCheck, EveryInputMatchesFiniteDifferences) {
  const int deg = std::get<0>(GetParam());
  const Output o = std::get<1>(GetParam());
  const CameraParams cam = testCamera();
  RasterSettings st;
  st.sh_degree = deg;
  st.sh_coeffs = kMaxShCoeffs;
  st.background[0] = 0.2f, st.background[1] = 0.5f, st.background[2] = 0.9f;
  const Scene<double> scene = smoothScene(cam, deg);
  const Loss loss = makeLoss(cam, o, 100u + static_cast<uint32_t>(deg));

  const Render<double> r = render(cam, st, scene);
  int visible = 0;
  for (int32_t rad : r.radii) visible += rad > 0;
  ASSERT_GE(visible, 8) << "test scene should be mostly visible";

  const Grads<double> g = backward(cam, st, scene, loss.wc, loss.wd, loss.wa);
  const std::string tag = std::string(outputName(o)) + " deg" + std::to_string(deg) + " ";
  checkArray(tag + "means", cam, st, scene, &Scene<double>::means, g.means, loss);
  checkArray(tag + "scales", cam, st, scene, &Scene<double>::scales, g.scales, loss);
  checkArray(tag + "rotations", cam, st, scene, &Scene<double>::rotations, g.rotations, loss);
  checkArray(tag + "opacities", cam, st, scene, &Scene<double>::opacities, g.opacities, loss);
  // Depth and alpha do not depend on colour: their SH gradient is exactly zero.
  const bool colour_used = o == Output::kColor || o == Output::kAll;
  checkArray(tag + "sh", cam, st, scene, &Scene<double>::sh, g.sh, loss, colour_used);
  const int K = scene.K, nb = (deg + 1) * (deg + 1);
  for (int i = 0; i < scene.size(); ++i)
    for (int k = 0; k < K; ++k)
      for (int ch = 0; ch < 3; ++ch) {
        const double v = g.sh[(static_cast<size_t>(i) * K + k) * 3 + ch];
        if (k >= nb || (i == 3 && ch == 2) || !colour_used) {
          EXPECT_EQ(v, 0.0) << "sh[" << i << "][" << k << "][" << ch << "]";
        }
      }
}

INSTANTIATE_TEST_SUITE_P(AllDegreesAllOutputs, RasterCpuGradientCheck,
                         ::testing::Combine(::testing::Values(0, 1, 2, 3),
                                            ::testing::Values(Output::kColor, Output::kDepth, Output::kAlpha)),
                         [](const auto& param_info) {
                           return std::string(outputName(std::get<1>(param_info.param))) + "_deg" +
                                  std::to_string(std::get<0>(param_info.param));
                         });

// A Gaussian whose mean lies outside the Jacobian clamp window (x/z beyond the image border
// + 0.15 W, rule 4) but whose footprint reaches into the image: the exact derivative of the
// clamped projection (rule 11) must match finite differences.
TEST(RasterCpuGradientCheckSpecial, JacobianClampIsDifferentiatedExactly) {
  const CameraParams cam = makeCamera(48, 40, 40.f, 40.f, 24.f, 20.f);
  RasterSettings st;
  st.sh_degree = 1;
  st.sh_coeffs = 4;
  Scene<double> s;
  s.K = 4;
  // lim_x_hi = (48 - 24 + 7.2) / 40 = 0.78; this mean has x/z = 0.9 (u = 60, 12 px past the border).
  s.add(1.8, 0.1, 2.0, 0.45, 0.3, 0.35, 0.9, 0.2, -0.3, 0.1, 0.3, 0.8, 0.6, 0.4);
  // And one clamped in y, below the image.
  s.add(-0.2, 1.9, 2.0, 0.3, 0.5, 0.35, 0.7, -0.2, 0.3, 0.4, 0.25, 0.5, 0.9, 0.3);
  for (double& v : s.sh) v += 0.05;
  const Render<double> r = render(cam, st, s);
  ASSERT_GT(r.radii[0], 0);
  ASSERT_GT(r.radii[1], 0);
  const Loss loss = makeLoss(cam, Output::kAll, 5u);
  const Grads<double> g = backward(cam, st, s, loss.wc, loss.wd, loss.wa);
  checkArray("clamp means", cam, st, s, &Scene<double>::means, g.means, loss);
  checkArray("clamp scales", cam, st, s, &Scene<double>::scales, g.scales, loss);
  checkArray("clamp rotations", cam, st, s, &Scene<double>::rotations, g.rotations, loss);
}

// Alpha clamp (rule 11): where opacity * G > 0.99 alpha is the constant 0.99, so those pixels
// contribute no gradient to the front Gaussian's opacity and geometry, while the Gaussian behind
// still sees the clamped transmittance. Exact derivative vs finite differences.
TEST(RasterCpuGradientCheckSpecial, AlphaClampIsDifferentiatedExactly) {
  const CameraParams cam = makeCamera(64, 48, 60.f, 60.f, 32.f, 24.f);
  RasterSettings st;
  st.background[0] = 0.3f, st.background[1] = 0.6f, st.background[2] = 0.1f;
  Scene<double> s;
  // sigma ~ 60 * 0.6 / 3 = 12 px; the clamped disk (|d| < 0.12 sigma) holds a few pixels.
  s.add(0.3 * 3 / 60, 0.2 * 3 / 60, 3.0, 0.6, 0.5, 0.05, 0.9, 0.1, 0.2, -0.1, 0.997, 0.9, -0.4, 0.3);
  s.add(0.1, -0.05, 4.0, 0.5, 0.6, 0.3, 0.8, -0.2, 0.1, 0.3, 0.3, -0.6, 1.2, 0.4);
  // Count the clamped pixels of the front Gaussian alone (alpha output exactly 0.99).
  int clamped = 0;
  Scene<double> front_only = s;
  for (auto* v : {&front_only.means, &front_only.scales, &front_only.rotations, &front_only.sh}) v->resize(v->size() / 2);
  front_only.opacities.resize(1);
  const Render<double> rf = render(cam, st, front_only);
  for (double a : rf.alpha) clamped += std::fabs(a - static_cast<double>(kAlphaMax)) < 1e-12;
  ASSERT_GE(clamped, 1) << "the test must exercise the clamp";
  const Loss loss = makeLoss(cam, Output::kAll, 77u);
  const Grads<double> g = backward(cam, st, s, loss.wc, loss.wd, loss.wa);
  checkArray("clamp2 means", cam, st, s, &Scene<double>::means, g.means, loss);
  checkArray("clamp2 scales", cam, st, s, &Scene<double>::scales, g.scales, loss);
  checkArray("clamp2 rotations", cam, st, s, &Scene<double>::rotations, g.rotations, loss);
  checkArray("clamp2 opacities", cam, st, s, &Scene<double>::opacities, g.opacities, loss);
  checkArray("clamp2 sh", cam, st, s, &Scene<double>::sh, g.sh, loss);
}

// Early termination (rule 8): five nearly opaque layers over the image centre, so most central
// pixels stop after three or four of them. The terminating Gaussian and those behind it get
// nothing from such a pixel; the ones in front see the truncated composite. Exact derivative of
// that piecewise-smooth function vs finite differences.
TEST(RasterCpuGradientCheckSpecial, EarlyTerminationIsDifferentiatedExactly) {
  const CameraParams cam = makeCamera(40, 32, 40.f, 40.f, 19.6f, 15.3f);
  RasterSettings st;
  st.background[1] = 0.7f;
  Scene<double> s;
  for (int k = 0; k < 5; ++k)
    s.add(0.03 * k - 0.05, 0.02 * (2 - k), 2.0 + 0.4 * k, 0.35 + 0.03 * k, 0.3, 0.2, 1, 0.1 * k, -0.2, 0.05 * k,
          0.93 + 0.01 * k, 0.2 * k - 0.4, 0.8 - 0.3 * k, 0.1);
  // Proof that termination happens: pixels where the back layer alone is clearly visible, yet the
  // five-layer image equals the image of the front four exactly (the back layer was never blended).
  auto subset = [&](int first, int count) {
    Scene<double> t;
    t.K = s.K;
    for (int i = first; i < first + count; ++i)
      t.add(s.means[3 * i], s.means[3 * i + 1], s.means[3 * i + 2], s.scales[3 * i], s.scales[3 * i + 1],
            s.scales[3 * i + 2], s.rotations[4 * i], s.rotations[4 * i + 1], s.rotations[4 * i + 2],
            s.rotations[4 * i + 3], s.opacities[i], s.sh[3 * i], s.sh[3 * i + 1], s.sh[3 * i + 2]);
    return t;
  };
  const Render<double> r5 = render(cam, st, s), r4 = render(cam, st, subset(0, 4)), rb = render(cam, st, subset(4, 1));
  int terminated = 0;
  for (size_t k = 0; k < r5.alpha.size(); ++k)
    terminated += rb.alpha[k] > 0.5 && r5.alpha[k] == r4.alpha[k] && r5.color[k] == r4.color[k];
  ASSERT_GE(terminated, 10) << "the test must exercise early termination";
  const Loss loss = makeLoss(cam, Output::kAll, 55u);
  const Grads<double> g = backward(cam, st, s, loss.wc, loss.wd, loss.wa);
  checkArray("term means", cam, st, s, &Scene<double>::means, g.means, loss);
  checkArray("term scales", cam, st, s, &Scene<double>::scales, g.scales, loss);
  checkArray("term rotations", cam, st, s, &Scene<double>::rotations, g.rotations, loss);
  checkArray("term opacities", cam, st, s, &Scene<double>::opacities, g.opacities, loss);
  checkArray("term sh", cam, st, s, &Scene<double>::sh, g.sh, loss);
}

// dL_dmeans2d (NDC units, rule 12): shifting the principal point by delta moves every projected
// mean by delta pixels and nothing else (away from the Jacobian clamp), so
// dL/dcx = sum_i dL/du_i = sum_i dL_dmeans2d[i].x * 2 / W (and likewise for cy, v, H).
TEST(RasterCpuGradientCheckSpecial, Means2dIsThePixelMeanGradientInNdcUnits) {
  CameraParams cam = makeCamera(45, 38, 52.f, 48.f, 21.f, 19.f);
  RasterSettings st;
  const Scene<double> s = randomScene(11u, 8, 1, cam, 2.0, 3.0, 0.05, 0.2, 0.15, 0.34);
  const Loss loss = makeLoss(cam, Output::kAll, 9u);
  const Grads<double> g = backward(cam, st, s, loss.wc, loss.wd, loss.wa);
  double sum_u = 0, sum_v = 0;
  for (int i = 0; i < s.size(); ++i) sum_u += g.means2d[2 * i] * 2.0 / cam.width, sum_v += g.means2d[2 * i + 1] * 2.0 / cam.height;
  // 2^-14 px: exactly representable added to cx, cy (float); small enough that no pixel's alpha
  // crosses the 1/255 skip threshold (a jump that would dominate a coarse difference).
  const float kStep = 1.0f / 16384;
  auto lossAt = [&](float dcx, float dcy) {
    CameraParams c = cam;
    c.cx += dcx, c.cy += dcy;
    return loss(c, st, s);
  };
  const double dcx = (lossAt(kStep, 0) - lossAt(-kStep, 0)) / (2.0 * static_cast<double>(kStep));
  const double dcy = (lossAt(0, kStep) - lossAt(0, -kStep)) / (2.0 * static_cast<double>(kStep));
  EXPECT_GT(std::fabs(dcx), 1e-2);
  EXPECT_GT(std::fabs(dcy), 1e-2);
  EXPECT_NEAR(sum_u, dcx, 1e-5 * std::fabs(dcx) + 1e-8);
  EXPECT_NEAR(sum_v, dcy, 1e-5 * std::fabs(dcy) + 1e-8);
}

// abs_means2d_grad (rule 12, absolute): per axis, the sum over the pixels of |that pixel's contribution|. The
// contributions are linear in each pixel's output gradient, so pixel p's is the plain (signed) dL_dmeans2d of a
// backward whose output gradient is zero except at p: the reference is that, one backward per pixel.
TEST(RasterCpuGradientCheckSpecial, AbsMeans2dIsTheSumOfPerPixelAbsoluteContributions) {
  const CameraParams cam = makeCamera(19, 14, 22.f, 21.f, 9.3f, 6.8f);  // two partial tiles
  RasterSettings st;
  st.background[1] = 0.4f;
  const Scene<double> s = randomScene(17u, 12, 1, cam, 2.0, 3.5, 0.05, 0.3, 0.2, 0.6);
  const Loss loss = makeLoss(cam, Output::kAll, 23u);
  RasterSettings abs_st = st;
  abs_st.abs_means2d_grad = true;
  const Grads<double> g_abs = backward(cam, abs_st, s, loss.wc, loss.wd, loss.wa);
  const Grads<double> g = backward(cam, st, s, loss.wc, loss.wd, loss.wa);
  const size_t HW = static_cast<size_t>(cam.width) * cam.height, N = static_cast<size_t>(s.size());
  std::vector<double> ref(2 * N, 0.0), signed_sum(2 * N, 0.0);
  for (size_t p = 0; p < HW; ++p) {
    std::vector<double> wc(3 * HW, 0.0), wd(HW, 0.0), wa(HW, 0.0);
    for (size_t c = 0; c < 3; ++c) wc[c * HW + p] = loss.wc[c * HW + p];
    wd[p] = loss.wd[p], wa[p] = loss.wa[p];
    const Grads<double> gp = backward(cam, st, s, wc, wd, wa);
    for (size_t k = 0; k < 2 * N; ++k) ref[k] += std::fabs(gp.means2d[k]), signed_sum[k] += gp.means2d[k];
  }
  int large = 0;
  for (size_t k = 0; k < 2 * N; ++k) {
    EXPECT_NEAR(g_abs.means2d[k], ref[k], 1e-9 * (1.0 + ref[k])) << k;
    EXPECT_NEAR(g.means2d[k], signed_sum[k], 1e-9 * (1.0 + std::fabs(signed_sum[k]))) << k;  // linearity itself
    EXPECT_GE(g_abs.means2d[k], std::fabs(g.means2d[k]) - 1e-12) << k;
    large += g_abs.means2d[k] > 2.0 * std::fabs(g.means2d[k]) + 1e-6;
  }
  EXPECT_GE(large, 2) << "a scene where pixels pull some means both ways (else the test shows nothing)";
  // Every other gradient is the same with the switch.
  EXPECT_EQ(g_abs.means, g.means);
  EXPECT_EQ(g_abs.opacities, g.opacities);
  EXPECT_EQ(g_abs.sh, g.sh);
}

}  // namespace
}  // namespace geogs::raster::test
