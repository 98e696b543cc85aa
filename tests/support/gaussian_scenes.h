// Seeded random Gaussian scenes for the rasterizer and mapper tests, in plain host arrays (no CUDA, no torch):
//  * wellConditionedScene: Gaussians inside the image at a chosen depth, moderate scales and opacities (the CPU
//    oracle's finite-difference and forward tests, where clamps and culling would hide the derivatives);
//  * stressScene: a scene and its camera that exercise every special case of the kernels (culling, the near
//    plane, the alpha and colour clamps, tile clipping, unnormalised quaternions; the GPU-vs-CPU parity tests).
// tests/support/torch_scene.h holds the same for torch tensors (the mapper-core tests).
#pragma once

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "cuda_rasterizer/rasterizer.h"

namespace geogs::test {

/// N Gaussians in the rasterizer's layout: means [N,3], scales [N,3], rotations [N,4] (w, x, y, z),
/// opacities [N], sh [N,K,3] (K rows stored per Gaussian).
template <typename T>
struct GaussianScene {
  int K = 1;  // SH rows stored per Gaussian
  std::vector<T> means, scales, rotations, opacities, sh;
  int size() const { return static_cast<int>(opacities.size()); }

  /// Appends a Gaussian; sh_dc is the DC coefficient per channel, the higher rows are zero.
  void add(T x, T y, T z, T sx, T sy, T sz, T qw, T qx, T qy, T qz, T opacity, T r, T g, T b) {
    means.insert(means.end(), {x, y, z});
    scales.insert(scales.end(), {sx, sy, sz});
    rotations.insert(rotations.end(), {qw, qx, qy, qz});
    opacities.push_back(opacity);
    sh.insert(sh.end(), {r, g, b});
    sh.insert(sh.end(), static_cast<size_t>(3 * (K - 1)), T(0));
  }
  raster::GaussianInputs<T> inputs() const {
    raster::GaussianInputs<T> in;
    in.num_gaussians = size();
    in.means = means.data();
    in.scales = scales.data();
    in.rotations = rotations.data();
    in.opacities = opacities.data();
    in.sh = sh.data();
    return in;
  }
  template <typename U>
  GaussianScene<U> cast() const {
    GaussianScene<U> s;
    s.K = K;
    auto cv = [](const std::vector<T>& v) { return std::vector<U>(v.begin(), v.end()); };
    s.means = cv(means), s.scales = cv(scales), s.rotations = cv(rotations), s.opacities = cv(opacities);
    s.sh = cv(sh);
    return s;
  }
};

/// Seeded random scene in front of an identity camera looking down +z: means spread over the
/// image at depth [zmin, zmax], anisotropic scales, random rotations, opacities in [omin, omax],
/// positive-ish SH DC and small higher-order SH.
inline GaussianScene<double> wellConditionedScene(uint32_t seed, int N, int K, const raster::CameraParams& cam, double zmin, double zmax,
                                 double smin, double smax, double omin, double omax) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(0, 1);
  GaussianScene<double> s;
  s.K = K;
  for (int i = 0; i < N; ++i) {
    const double z = zmin + (zmax - zmin) * U(rng);
    // Pixel position inside the image with a margin of 4 px.
    const double u = 4 + (cam.width - 8) * U(rng), v = 4 + (cam.height - 8) * U(rng);
    const double x = (u - cam.cx) * z / cam.fx, y = (v - cam.cy) * z / cam.fy;
    double q[4];
    for (double& qi : q) qi = 2 * U(rng) - 1;
    s.add(x, y, z, smin + (smax - smin) * U(rng), smin + (smax - smin) * U(rng), smin + (smax - smin) * U(rng),
          q[0], q[1], q[2], q[3], omin + (omax - omin) * U(rng), 0.4 + 0.8 * U(rng), 0.4 + 0.8 * U(rng),
          0.4 + 0.8 * U(rng));
    for (int k = 1; k < K; ++k)
      for (int ch = 0; ch < 3; ++ch) s.sh[(static_cast<size_t>(i) * K + k) * 3 + ch] = 0.3 * (2 * U(rng) - 1);
  }
  return s;
}

struct SceneInView {
  raster::CameraParams cam;
  raster::RasterSettings settings;
  int n = 0;
  std::vector<float> means, scales, rotations, opacities, sh;
};

/// Row-major rotation from an axis-angle vector (Rodrigues).
inline void axisAngleToRot(double ax, double ay, double az, double R[9]) {
  const double th = std::sqrt(ax * ax + ay * ay + az * az);
  double k[3] = {1, 0, 0};
  if (th > 0) k[0] = ax / th, k[1] = ay / th, k[2] = az / th;
  const double c = std::cos(th), s = std::sin(th), v = 1 - c;
  R[0] = c + k[0] * k[0] * v, R[1] = k[0] * k[1] * v - k[2] * s, R[2] = k[0] * k[2] * v + k[1] * s;
  R[3] = k[1] * k[0] * v + k[2] * s, R[4] = c + k[1] * k[1] * v, R[5] = k[1] * k[2] * v - k[0] * s;
  R[6] = k[2] * k[0] * v - k[1] * s, R[7] = k[2] * k[1] * v + k[0] * s, R[8] = c + k[2] * k[2] * v;
}

/// Seeded random scene seen by a pinhole camera with an off-centre principal point. Gaussians
/// are placed in camera space (so their on-screen size is controlled) and mapped to the world:
/// screen sigmas log-uniform in [0.3, 12] px, 30% flattened (surface-like), unnormalised
/// quaternions, opacities in (0.02, 0.98) with 1% below 1/255 (culled), 3% behind the near plane,
/// means up to 30% of the image outside it on each side (clamp window and tile clipping), SH
/// degree 3 with negative colours (clamp masks).
struct StressSceneKnobs {
  double opacity_hi = 0.98;  // upper end of the opacity range; > 0.99 exercises the alpha clamp
  double sigma_px_lo = 0.3, sigma_px_ratio = 40.0;  // screen sigmas log-uniform in [lo, lo * ratio]
  int sh_degree = 3;                                // coefficients stored: always K = 16
};

inline SceneInView stressScene(int width, int height, float f, int n, uint32_t seed,
                                 const StressSceneKnobs& knobs = StressSceneKnobs()) {
  SceneInView s;
  s.cam.width = width;
  s.cam.height = height;
  s.cam.fx = f;
  s.cam.fy = f * 1.01f;
  s.cam.cx = 0.5f * width - 0.9f;  // off-centre: exercises the principal-point terms
  s.cam.cy = 0.5f * height + 1.3f;
  double R[9];
  axisAngleToRot(0.05, -0.12, 0.08, R);
  const double t[3] = {0.1, -0.2, 0.3};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) s.cam.T_cam_world[4 * r + c] = static_cast<float>(R[3 * r + c]);
    s.cam.T_cam_world[4 * r + 3] = static_cast<float>(t[r]);
  }
  s.settings.sh_degree = knobs.sh_degree;
  s.settings.sh_coeffs = 16;
  s.settings.background[0] = 0.1f;
  s.settings.background[1] = 0.25f;
  s.settings.background[2] = 0.4f;
  s.n = n;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::normal_distribution<double> N01(0.0, 1.0);
  s.means.resize(3 * n);
  s.scales.resize(3 * n);
  s.rotations.resize(4 * n);
  s.opacities.resize(n);
  s.sh.resize(static_cast<size_t>(n) * 16 * 3);
  for (int i = 0; i < n; ++i) {
    double z = 0.5 + 7.5 * U(rng);
    if (U(rng) < 0.03) z = -1.0 + 1.005 * U(rng);  // behind the camera or before the near plane
    const double u = (-0.3 + 1.6 * U(rng)) * width, v = (-0.3 + 1.6 * U(rng)) * height;
    const double cx = s.cam.cx, cy = s.cam.cy, fx = s.cam.fx, fy = s.cam.fy;
    const double pc[3] = {(u - cx) / fx * z, (v - cy) / fy * z, z};
    for (int r = 0; r < 3; ++r)  // point_in_world = R^T (point_in_cam - t)
      s.means[3 * i + r] = static_cast<float>(R[r] * (pc[0] - t[0]) + R[3 + r] * (pc[1] - t[1]) +
                                              R[6 + r] * (pc[2] - t[2]));
    const double sigma_px = knobs.sigma_px_lo * std::pow(knobs.sigma_px_ratio, U(rng));
    const double sigma_m = sigma_px * std::abs(z) / static_cast<double>(f);
    const bool flat = U(rng) < 0.3;
    for (int k = 0; k < 3; ++k) {
      double sk = sigma_m * (0.3 + 1.2 * U(rng));
      if (flat && k == 2) sk *= 0.02;
      s.scales[3 * i + k] = static_cast<float>(sk);
    }
    double q[4], qn = 0;
    for (double& qk : q) qk = N01(rng), qn += qk * qk;
    const double target_norm = 0.5 + 1.5 * U(rng);  // unnormalised on purpose
    for (int k = 0; k < 4; ++k) s.rotations[4 * i + k] = static_cast<float>(q[k] / std::sqrt(qn) * target_norm);
    s.opacities[i] = static_cast<float>(U(rng) < 0.01 ? 0.003 * U(rng) : 0.02 + (knobs.opacity_hi - 0.02) * U(rng));
    float* sh = &s.sh[static_cast<size_t>(i) * 48];
    for (int c = 0; c < 3; ++c) sh[c] = static_cast<float>(1.2 * N01(rng));
    for (int k = 3; k < 48; ++k) sh[k] = static_cast<float>(0.15 * N01(rng));
  }
  return s;
}

}  // namespace geogs::test
