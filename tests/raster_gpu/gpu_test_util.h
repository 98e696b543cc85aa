// Helpers for the GPU tests: RAII device buffers, seeded random scenes, comparison metrics.
#pragma once

#include <cuda_runtime_api.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "cuda_rasterizer/rasterizer.h"

namespace geogs::raster::test {

inline void cudaCheck(cudaError_t e, const char* what) {
  if (e != cudaSuccess) throw std::runtime_error(std::string(what) + ": " + cudaGetErrorString(e));
}

/// Owning device buffer of T.
template <typename T>
class DeviceBuffer {
 public:
  DeviceBuffer() = default;
  explicit DeviceBuffer(size_t n) { resize(n); }
  explicit DeviceBuffer(const std::vector<T>& host) {
    resize(host.size());
    upload(host);
  }
  DeviceBuffer(const DeviceBuffer&) = delete;
  DeviceBuffer& operator=(const DeviceBuffer&) = delete;
  ~DeviceBuffer() {
    if (ptr_) cudaFree(ptr_);
  }
  void resize(size_t n) {
    if (n <= capacity_) {
      size_ = n;
      return;
    }
    if (ptr_) cudaCheck(cudaFree(ptr_), "cudaFree");
    ptr_ = nullptr;
    cudaCheck(cudaMalloc(reinterpret_cast<void**>(&ptr_), std::max<size_t>(n, 1) * sizeof(T)), "cudaMalloc");
    size_ = capacity_ = n;
  }
  void upload(const std::vector<T>& host) {
    resize(host.size());
    cudaCheck(cudaMemcpy(ptr_, host.data(), host.size() * sizeof(T), cudaMemcpyHostToDevice), "upload");
  }
  std::vector<T> download() const {
    std::vector<T> host(size_);
    cudaCheck(cudaMemcpy(host.data(), ptr_, size_ * sizeof(T), cudaMemcpyDeviceToHost), "download");
    return host;
  }
  /// Fills every byte with 0xFF: NaN for floats, -1 for ints; proves that outputs get written.
  void poison() { cudaCheck(cudaMemset(ptr_, 0xFF, size_ * sizeof(T)), "poison"); }
  T* get() { return ptr_; }
  const T* get() const { return ptr_; }
  size_t size() const { return size_; }

 private:
  T* ptr_ = nullptr;
  size_t size_ = 0, capacity_ = 0;
};

/// BufferAlloc backed by a DeviceBuffer<char> that only grows.
inline BufferAlloc growingAlloc(DeviceBuffer<char>& buf) {
  return [&buf](size_t bytes) {
    buf.resize(bytes);
    return buf.get();
  };
}

struct HostScene {
  CameraParams cam;
  RasterSettings settings;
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
struct SceneKnobs {
  double opacity_hi = 0.98;  // upper end of the opacity range; > 0.99 exercises the alpha clamp
  double sigma_px_lo = 0.3, sigma_px_ratio = 40.0;  // screen sigmas log-uniform in [lo, lo * ratio]
  int sh_degree = 3;                                // coefficients stored: always K = 16
};

inline HostScene makeRandomScene(int width, int height, float f, int n, uint32_t seed,
                                 const SceneKnobs& knobs = SceneKnobs()) {
  HostScene s;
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

struct DeviceScene {
  DeviceBuffer<float> means, scales, rotations, opacities, sh;
  explicit DeviceScene(const HostScene& h)
      : means(h.means), scales(h.scales), rotations(h.rotations), opacities(h.opacities), sh(h.sh) {}
  GaussianInputs<float> inputs(int n) const {
    GaussianInputs<float> in;
    in.num_gaussians = n;
    in.means = means.get();
    in.scales = scales.get();
    in.rotations = rotations.get();
    in.opacities = opacities.get();
    in.sh = sh.get();
    return in;
  }
};

inline GaussianInputs<float> hostInputs(const HostScene& h) {
  GaussianInputs<float> in;
  in.num_gaussians = h.n;
  in.means = h.means.data();
  in.scales = h.scales.data();
  in.rotations = h.rotations.data();
  in.opacities = h.opacities.data();
  in.sh = h.sh.data();
  return in;
}

struct VecCompare {
  double cosine = 0, rel_norm_diff = 0, rel_l2_err = 0, max_abs = 0;
  bool finite = true;
};

/// Cosine similarity, relative norm difference | |a| - |b| | / |b| and relative L2 error
/// |a - b| / |b| of a (CUDA) against b (CPU reference), in double.
inline VecCompare compareVectors(const std::vector<float>& a, const std::vector<float>& b) {
  VecCompare r;
  double ab = 0, aa = 0, bb = 0, dd = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!std::isfinite(a[i])) r.finite = false;
    const double x = a[i], y = b[i];
    ab += x * y, aa += x * x, bb += y * y, dd += (x - y) * (x - y);
    r.max_abs = std::max(r.max_abs, std::abs(x - y));
  }
  r.cosine = ab / std::sqrt(aa * bb);
  r.rel_norm_diff = std::abs(std::sqrt(aa) - std::sqrt(bb)) / std::sqrt(bb);
  r.rel_l2_err = std::sqrt(dd / bb);
  return r;
}

}  // namespace geogs::raster::test
