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
#include "tests/support/gaussian_scenes.h"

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

using HostScene = geogs::test::SceneInView;
using SceneKnobs = geogs::test::StressSceneKnobs;
using geogs::test::axisAngleToRot;

/// The kernels' stress scene (tests/support/gaussian_scenes.h).
inline HostScene makeRandomScene(int width, int height, float f, int n, uint32_t seed,
                                 const SceneKnobs& knobs = SceneKnobs()) {
  return geogs::test::stressScene(width, height, f, n, seed, knobs);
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
