// Differentiable 3D Gaussian Splatting rasterizer: the plain C++ contract shared by the CPU
// reference (cpu_rasterizer.cpp, the test oracle) and the CUDA kernels (cuda/*.cu).
//
// No libtorch and no CUDA headers here: gaussian_mapper/ wraps these in a torch autograd function,
// and the CUDA target is compiled by nvcc behind these declarations (the Ceres pattern).
//
// Conventions (identical in both back-ends; tests compare them):
//  * Camera: pinhole with fx, fy, cx, cy in pixels; pixel (u, v) has its centre at integer
//    coordinates, i.e. a point projects to u = fx * x / z + cx. Pose T_cam_world (row-major 3x4
//    [R | t]) maps point_in_world to point_in_cam = R * point_in_world + t; +z looks forward.
//  * Gaussians are culled when z <= near_plane (or z > far_plane), or when their projected
//    3-sigma extent misses the image.
//  * 2D covariance: EWA (Zwicker et al. 2001 / Kerbl et al. 2023 Eq. 5) J W Sigma W^T J^T with
//    the Jacobian J of the full pinhole projection, plus kLowPass on the diagonal. The
//    perspective Jacobian is evaluated at the mean with x/z, y/z clamped to 1.3x the half field
//    of view (as 3DGS does) so that Gaussians far outside the frustum do not explode.
//  * Screen radius: ceil(3 * sqrt(lambda_max)) of the 2D covariance ("opacity-aware": Gaussians
//    whose peak alpha is below kAlphaMin are dropped; the radius is additionally shrunk to the
//    extent where alpha falls below kAlphaMin: r = ceil(sqrt(2 ln(255 * opacity) * lambda_max)),
//    capped by the 3-sigma radius).
//  * Tiles of kTileSize x kTileSize pixels; per tile Gaussians are sorted front to back by
//    view-space depth z; alpha = min(kAlphaMax, opacity * exp(-0.5 d^T Sigma2D^{-1} d)); a
//    Gaussian is skipped for a pixel when alpha < kAlphaMin; a pixel stops once transmittance
//    would fall below kTransmittanceMin (that Gaussian is not blended).
//  * Colour from SH (degree <= 3, real SH basis of 3DGS) along the direction from the camera
//    centre to the mean, plus 0.5, clamped at 0 (the clamp masks its gradient).
//  * Outputs: color = sum_i c_i w_i + T_final * background, w_i = alpha_i * T_i;
//    depth = sum_i z_i w_i (NOT divided by alpha; divide outside if a normalised depth is wanted);
//    alpha = 1 - T_final.
//  * dL_dmeans2d is the gradient w.r.t. the projected mean in NDC units (u_ndc = (2u + 1) / W - 1),
//    i.e. dL/du * W / 2 and dL/dv * H / 2, as 3DGS reports it, so that density-control gradient
//    thresholds (2e-4 in 3DGS / Photo-SLAM configs) carry over.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>

namespace geogs::raster {

constexpr int kTileSize = 16;                  // 16x16 tiles (3DGS BLOCK_X/BLOCK_Y)
constexpr float kLowPass = 0.3f;               // px^2 added to the 2D covariance (anti-aliasing)
constexpr float kAlphaMax = 0.99f;             // alpha clamp, keeps 1 - alpha invertible in backward
constexpr float kAlphaMin = 1.0f / 255.0f;     // below one 8-bit level: no visible contribution
constexpr float kTransmittanceMin = 1e-4f;     // early ray termination
constexpr int kMaxShDegree = 3;
constexpr int kMaxShCoeffs = 16;               // (kMaxShDegree + 1)^2

struct CameraParams {
  int width = 0, height = 0;
  float fx = 0, fy = 0, cx = 0, cy = 0;
  float T_cam_world[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};  // row-major [R | t]
  float near_plane = 0.01f;  // metres
  float far_plane = 1000.0f;
};

struct RasterSettings {
  int sh_degree = 0;       // active SH degree, 0..3
  int sh_coeffs = 1;       // K: SH coefficient rows stored per Gaussian, >= (sh_degree + 1)^2
  float background[3] = {0, 0, 0};
};

/// Inputs. T = float (CUDA, CPU) or double (CPU, gradient checks). Device pointers for CUDA.
template <typename T>
struct GaussianInputs {
  int num_gaussians = 0;          // N
  const T* means = nullptr;       // (N, 3) world frame
  const T* scales = nullptr;      // (N, 3) activated (exp of log-scales), metres
  const T* rotations = nullptr;   // (N, 4) quaternion (w, x, y, z); normalised inside
  const T* opacities = nullptr;   // (N, 1) activated (sigmoid of logits), in (0, 1)
  const T* sh = nullptr;          // (N, K, 3) SH coefficients, DC first
};

template <typename T>
struct RenderOutputs {
  T* color = nullptr;             // (3, H, W) planar
  T* depth = nullptr;             // (1, H, W)
  T* alpha = nullptr;             // (1, H, W)
  int32_t* radii = nullptr;       // (N) screen radius in pixels, 0 = not rendered
};

template <typename T>
struct OutputGrads {
  const T* dL_dcolor = nullptr;   // (3, H, W)
  const T* dL_ddepth = nullptr;   // (1, H, W), may be null (= zero)
  const T* dL_dalpha = nullptr;   // (1, H, W), may be null (= zero)
};

template <typename T>
struct GaussianGrads {
  T* dL_dmeans = nullptr;         // (N, 3)
  T* dL_dscales = nullptr;        // (N, 3)
  T* dL_drotations = nullptr;     // (N, 4)
  T* dL_dopacities = nullptr;     // (N, 1)
  T* dL_dsh = nullptr;            // (N, K, 3)
  T* dL_dmeans2d = nullptr;       // (N, 2) NDC units (see above); may be null
};

// ----------------------------------------------------------------------------------------------
// CPU reference (OpenMP across tiles). Backward recomputes what it needs from the inputs, so the
// only state is the inputs themselves. All output/grad buffers are overwritten (not accumulated).
// ----------------------------------------------------------------------------------------------
template <typename T>
void forwardCpu(const CameraParams& cam, const RasterSettings& settings, const GaussianInputs<T>& in,
                const RenderOutputs<T>& out);

template <typename T>
void backwardCpu(const CameraParams& cam, const RasterSettings& settings, const GaussianInputs<T>& in,
                 const OutputGrads<T>& dout, const GaussianGrads<T>& grads);

// ----------------------------------------------------------------------------------------------
// CUDA (only when built with GEOGS_CUDA_KERNELS; check cudaKernelsAvailable()). All pointers are
// device pointers; `stream` is a cudaStream_t. Forward state lives in three byte buffers that the
// caller allocates through `alloc` (e.g. by resizing a torch uint8 tensor) and hands back to
// backward unchanged. No host synchronisation inside forward/backward except reading the number
// of tile-Gaussian pairs (needed to size the sort buffer).
// ----------------------------------------------------------------------------------------------
using BufferAlloc = std::function<char*(size_t bytes)>;

struct CudaForwardState {
  const char* geometry = nullptr;  // per-Gaussian projected data
  const char* binning = nullptr;   // per (tile, Gaussian) pair keys/values
  const char* image = nullptr;     // per-pixel final transmittance and contributor count, tile ranges
  int num_rendered = 0;            // number of (tile, Gaussian) pairs
};

bool cudaKernelsAvailable();  // compiled in and a device is present

/// Returns the state to pass to backwardCuda. geometry/binning/image allocators are called once each.
CudaForwardState forwardCuda(const CameraParams& cam, const RasterSettings& settings,
                             const GaussianInputs<float>& in, const RenderOutputs<float>& out,
                             const BufferAlloc& geometry_alloc, const BufferAlloc& binning_alloc,
                             const BufferAlloc& image_alloc, void* stream);

/// Gradient buffers must be zeroed by the caller (kernels accumulate with atomics where needed).
void backwardCuda(const CameraParams& cam, const RasterSettings& settings, const GaussianInputs<float>& in,
                  const CudaForwardState& state, const OutputGrads<float>& dout,
                  const GaussianGrads<float>& grads, void* stream);

}  // namespace geogs::raster
