// Helpers of the CPU rasterizer tests: a Gaussian scene held in std::vectors, camera setup,
// render / backward wrappers, and seeded random scenes.
#pragma once

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "cuda_rasterizer/rasterizer.h"
#include "tests/support/gaussian_scenes.h"

namespace geogs::raster::test {

template <typename T>
using Scene = geogs::test::GaussianScene<T>;

/// Identity-pose pinhole camera.
inline CameraParams makeCamera(int W, int H, float fx, float fy, float cx, float cy) {
  CameraParams c;
  c.width = W, c.height = H, c.fx = fx, c.fy = fy, c.cx = cx, c.cy = cy;
  return c;
}

/// A proper rotation about an arbitrary axis plus translation, for non-trivial poses.
inline void setPose(CameraParams* c, double ax, double ay, double az, double angle, double tx, double ty, double tz) {
  const double n = std::sqrt(ax * ax + ay * ay + az * az);
  ax /= n, ay /= n, az /= n;
  const double s = std::sin(angle), co = std::cos(angle), C = 1 - co;
  const double R[9] = {co + ax * ax * C,      ax * ay * C - az * s, ax * az * C + ay * s,
                       ay * ax * C + az * s,  co + ay * ay * C,     ay * az * C - ax * s,
                       az * ax * C - ay * s,  az * ay * C + ax * s, co + az * az * C};
  const double t[3] = {tx, ty, tz};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) c->T_cam_world[4 * i + j] = static_cast<float>(R[3 * i + j]);
    c->T_cam_world[4 * i + 3] = static_cast<float>(t[i]);
  }
}

template <typename T>
struct Render {
  int W = 0, H = 0;
  std::vector<T> color, depth, alpha;
  std::vector<int32_t> radii;
  T at(int ch, int x, int y) const { return color[static_cast<size_t>(ch) * W * H + static_cast<size_t>(y) * W + x]; }
  T depthAt(int x, int y) const { return depth[static_cast<size_t>(y) * W + x]; }
  T alphaAt(int x, int y) const { return alpha[static_cast<size_t>(y) * W + x]; }
};

template <typename T>
Render<T> render(const CameraParams& cam, const RasterSettings& settings, const Scene<T>& scene) {
  Render<T> r;
  r.W = cam.width, r.H = cam.height;
  const size_t HW = static_cast<size_t>(cam.width) * cam.height;
  r.color.assign(3 * HW, T(-1)), r.depth.assign(HW, T(-1)), r.alpha.assign(HW, T(-1));
  r.radii.assign(static_cast<size_t>(scene.size()), -1);
  RenderOutputs<T> out;
  out.color = r.color.data(), out.depth = r.depth.data(), out.alpha = r.alpha.data(), out.radii = r.radii.data();
  forwardCpu<T>(cam, settings, scene.inputs(), out);
  return r;
}

template <typename T>
struct Grads {
  std::vector<T> means, scales, rotations, opacities, sh, means2d;
};

/// Backward with the given output gradients (dL_ddepth / dL_dalpha may be empty = null).
template <typename T>
Grads<T> backward(const CameraParams& cam, const RasterSettings& settings, const Scene<T>& scene,
                  const std::vector<T>& gc, const std::vector<T>& gd, const std::vector<T>& ga) {
  Grads<T> g;
  const size_t N = static_cast<size_t>(scene.size());
  const T kPoison = T(12345);  // outputs must be overwritten, not accumulated
  g.means.assign(3 * N, kPoison), g.scales.assign(3 * N, kPoison), g.rotations.assign(4 * N, kPoison);
  g.opacities.assign(N, kPoison), g.sh.assign(N * scene.K * 3, kPoison), g.means2d.assign(2 * N, kPoison);
  OutputGrads<T> dout;
  dout.dL_dcolor = gc.data();
  dout.dL_ddepth = gd.empty() ? nullptr : gd.data();
  dout.dL_dalpha = ga.empty() ? nullptr : ga.data();
  GaussianGrads<T> gg;
  gg.dL_dmeans = g.means.data(), gg.dL_dscales = g.scales.data(), gg.dL_drotations = g.rotations.data();
  gg.dL_dopacities = g.opacities.data(), gg.dL_dsh = g.sh.data(), gg.dL_dmeans2d = g.means2d.data();
  backwardCpu<T>(cam, settings, scene.inputs(), dout, gg);
  return g;
}

/// Seeded random scene in front of an identity camera (tests/support/gaussian_scenes.h).
inline Scene<double> randomScene(uint32_t seed, int N, int K, const CameraParams& cam, double zmin, double zmax,
                                 double smin, double smax, double omin, double omax) {
  return geogs::test::wellConditionedScene(seed, N, K, cam, zmin, zmax, smin, smax, omin, omax);
}

inline std::vector<double> randomWeights(uint32_t seed, size_t n) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-1, 1);
  std::vector<double> w(n);
  for (double& x : w) x = U(rng);
  return w;
}

}  // namespace geogs::raster::test
