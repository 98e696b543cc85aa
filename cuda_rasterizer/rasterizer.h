// Differentiable 3D Gaussian Splatting rasterizer: the plain C++ contract shared by the CPU
// reference (cpu_rasterizer.cpp, the test oracle) and the CUDA kernels (cuda/*.cu).
//
// No libtorch and no CUDA headers here: gaussian_mapper/ wraps these in a torch autograd function,
// and the CUDA target is compiled by nvcc behind these declarations (the Ceres pattern).
//
// Conventions (identical in both back-ends; tests compare them). The CPU reference
// (cpu/cpu_rasterizer.cpp, cpu/raster_math.h) is the normative implementation of every rule below.
//
//  1. Camera and projection. Pinhole with fx, fy, cx, cy in pixels; pixel (px, py) has its centre
//     at integer coordinates (OpenCV convention). T_cam_world (row-major 3x4 [R | t]) maps
//     point_in_world p to point_in_cam t_c = R p + t; +z looks forward. The projected mean is
//       u = fx * t_c.x / t_c.z + cx,   v = fy * t_c.y / t_c.z + cy        (no FoV-only projection).
//     The camera centre is campos = -R^T t.
//  2. Depth culling: a Gaussian is culled when !(t_c.z > near_plane) or t_c.z > far_plane.
//  3. 3D covariance: Sigma = Rq diag(s)^2 Rq^T (Kerbl et al. 2023 Eq. 6), where Rq is the standard
//     rotation matrix of the NORMALISED quaternion q / |q|, q = (w, x, y, z):
//       Rq = [1-2(y2+z2)  2(xy-wz)  2(xz+wy); 2(xy+wz)  1-2(x2+z2)  2(yz-wx); 2(xz-wy)  2(yz+wx)  1-2(x2+y2)].
//  4. EWA 2D covariance (Zwicker et al. 2001; Kerbl et al. 2023 Eq. 5): cov = (J R) Sigma (J R)^T,
//       J = [fx/z  0  -fx*rx/z;  0  fy/z  -fy*ry/z],  z = t_c.z,
//     with the CLAMPED ratios rx = clamp(t_c.x/z, -(cx + 0.15 W)/fx, (W - cx + 0.15 W)/fx) and
//     ry = clamp(t_c.y/z, -(cy + 0.15 H)/fy, (H - cy + 0.15 H)/fy). For a centred principal point
//     (cx = W/2) these are exactly 3DGS's +-1.3 tan(fov_x / 2); for an off-centre one the clamp
//     window follows the real image borders, widened by 0.15 W (resp. 0.15 H) on each side.
//     Low-pass: a = cov_xx + kLowPass, b = cov_xy, c = cov_yy + kLowPass.
//     det = a c - b^2; culled when !(det > 0). Conic (inverse): (A, B, C) = (c, -b, a) / det.
//  5. Screen radius (opacity-aware). lambda_max = (a + c)/2 + sqrt(max(0, (a - c)^2/4 + b^2))
//     (exact largest eigenvalue; 3DGS's max(0.1, .) floor is NOT used). A Gaussian with
//     !(255 * opacity > 1) is culled (its peak alpha is below kAlphaMin). Otherwise
//       extent = sqrt(lambda_max) * min(3, sqrt(2 ln(255 * opacity))),   radius = ceil(extent),
//     i.e. the 3-sigma ellipse, shrunk to the contour where opacity * G = 1/255 when that is
//     smaller. radii[i] = radius (int32), or 0 when culled.
//  6. Tiles: kTileSize x kTileSize pixels, grid_x = ceil(W / 16), grid_y = ceil(H / 16). A
//     Gaussian covers the tile rectangle [x0, x1) x [y0, y1):
//       x0 = clamp(floor((u - radius) / 16), 0, grid_x),  x1 = clamp(floor((u + radius + 16) / 16), 0, grid_x)
//     (same for y with v, grid_y), i.e. exactly the tiles holding a pixel with |px - u| <= radius;
//     culled (radius 0) when the rectangle is empty ("misses the image"). Pixels of a covered tile
//     evaluate the Gaussian; pixels of other tiles never do. NOTE: this is NOT 3DGS getRect's
//     "+ BLOCK_X - 1" form, which drops the tile of the last pixel column/row inside the radius
//     whenever frac((u + radius) / 16) < 1/16 (a visible cut, and the image then changes under an
//     integer shift of the principal point; test RasterCpuPrincipalPoint.ArbitraryIntegerShift...).
//     A covered tile where no pixel's alpha reaches kAlphaMin (rule 8 would skip it everywhere) may be left
//     out of the Gaussian's tiles: the same output, less work (the CUDA forward does, tile_cull.h).
//  7. Per-tile order: ascending view-space depth z = t_c.z; equal depths are ordered by ascending
//     Gaussian index (stable), which is what a stable radix sort of (tile | depth) keys built
//     in index order gives (and, as the CUDA forward does it, a stable sort of the Gaussians by depth, then a
//     stable sort of their pairs, emitted in that order, by tile).
//  8. Blending, per pixel, front to back, T starts at 1 (Kerbl et al. 2023 Eq. 3):
//       d = (u - px, v - py);  power = -0.5 (A d.x^2 + C d.y^2) - B d.x d.y;  skip if power > 0;
//       G = exp(power);  alpha = min(kAlphaMax, opacity * G);  skip if alpha < kAlphaMin;
//       if T * (1 - alpha) < kTransmittanceMin: stop (this Gaussian is NOT blended);
//       w = alpha * T;  color += c * w;  depth += z * w;  T *= 1 - alpha.
//  9. Colour from SH (degree <= 3) evaluated at dir = (mean - campos) / |mean - campos| in WORLD
//     coordinates, real SH basis and sign convention of 3DGS (constants kShC0..kShC3 below):
//       c = C0 sh0 - C1 y sh1 + C1 z sh2 - C1 x sh3
//         + C2[0] xy sh4 + C2[1] yz sh5 + C2[2] (2zz - xx - yy) sh6 + C2[3] xz sh7 + C2[4] (xx - yy) sh8
//         + C3[0] y(3xx - yy) sh9 + C3[1] xyz sh10 + C3[2] y(4zz - xx - yy) sh11
//         + C3[3] z(2zz - 3xx - 3yy) sh12 + C3[4] x(4zz - xx - yy) sh13 + C3[5] z(xx - yy) sh14
//         + C3[6] x(xx - 3yy) sh15,
//     then c += 0.5 and c = max(c, 0) per channel (no upper clamp). sh rows beyond
//     (sh_degree + 1)^2 are ignored (zero gradient).
// 10. Outputs: color = sum_i c_i w_i + T_final * background, w_i = alpha_i * T_i;
//     depth = sum_i z_i w_i (NOT divided by alpha; divide outside if a normalised depth is wanted);
//     alpha = 1 - T_final.
// 11. Backward = the exact derivative of the forward function above, with every discrete decision
//     (culling, radius, tile set, order, alpha skip, early stop) held fixed. In particular:
//      * alpha clamp: when opacity * G > kAlphaMax, alpha is constant -> zero gradient to
//        opacity and to the geometry through G (3DGS passes the gradient through the clamp);
//      * colour clamp: a channel whose pre-clamp value is < 0 gets zero gradient (3DGS rule);
//      * Jacobian clamp: a clamped ratio rx (ry) is constant, so dJ/dt_c.x = 0 and
//        dJ02/dz = fx rx / z^2 (3DGS instead uses 2 fx t_c.x / z^3 with the clamped t_c.x);
//      * rotations: gradient w.r.t. the RAW quaternion through the normalisation,
//        dL/dq = (I - qn qn^T) / |q| * dL/dqn;
//      * scales / opacities: w.r.t. the activated values passed in (w.r.t. the log-scales and
//        logits with GaussianInputs::raw_parameters, CUDA);
//      * means: through u, v, the covariance (J depends on t_c), the depth z and the SH
//        direction.
// 12. dL_dmeans2d is the gradient w.r.t. the projected mean in NDC units (u_ndc = (2u + 1) / W - 1),
//     i.e. (dL/du * W / 2, dL/dv * H / 2), counting only the path through d in rule 8 (not the
//     covariance path), as 3DGS reports it, so that density-control gradient thresholds
//     (2e-4 in 3DGS / Photo-SLAM configs) carry over. With RasterSettings::abs_means2d_grad it is instead,
//     per axis, the sum over the pixels of the ABSOLUTE value of each pixel's contribution to that
//     gradient, in the same units (AbsGS's homodirectional gradient, gsplat's absgrad): a large Gaussian
//     whose pixels pull its mean in opposite directions has a small gradient but a large absolute sum.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>

#include "core/error.h"

namespace geogs::raster {

constexpr int kTileSize = 16;                  // 16x16 tiles (3DGS BLOCK_X/BLOCK_Y)
constexpr float kLowPass = 0.3f;               // px^2 added to the 2D covariance (anti-aliasing)
constexpr float kAlphaMax = 0.99f;             // alpha clamp, keeps 1 - alpha invertible in backward
constexpr float kAlphaMin = 1.0f / 255.0f;     // below one 8-bit level: no visible contribution
constexpr float kTransmittanceMin = 1e-4f;     // early ray termination
constexpr int kMaxShDegree = 3;
constexpr int kMaxShCoeffs = 16;               // (kMaxShDegree + 1)^2

// Real spherical-harmonics basis constants of 3DGS (sh_utils / forward.cu), rule 9 above.
constexpr double kShC0 = 0.28209479177387814;  // 1 / (2 sqrt(pi))
constexpr double kShC1 = 0.4886025119029199;   // sqrt(3) / (2 sqrt(pi))
constexpr double kShC2[5] = {1.0925484305920792, -1.0925484305920792, 0.31539156525252005,
                             -1.0925484305920792, 0.5462742152960396};
constexpr double kShC3[7] = {-0.5900435899266435, 2.890611442640554, -0.4570457994644658,
                             0.3731763325901154, -0.4570457994644658, 1.445305721320277,
                             -0.5900435899266435};

struct CameraParams {
  int width = 0, height = 0;
  float fx = 0, fy = 0, cx = 0, cy = 0;
  float T_cam_world[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};  // row-major [R | t]
  float near_plane = 0.01f;  // metres
  float far_plane = 1000.0f;

  /// Throws geogs::InputError "CameraParams: <field> = <value>: must be <rule>" (additive helper;
  /// forwardCpu/backwardCpu call it). Rules: width, height in [1, 32768]; fx, fy finite and > 0;
  /// cx, cy finite; 0 < near_plane < far_plane (far may be +inf); T_cam_world finite with an
  /// orthonormal rotation block (|R R^T - I| <= 1e-3 per entry, det R > 0).
  inline void Check() const;
};

struct RasterSettings {
  int sh_degree = 0;       // active SH degree, 0..3
  int sh_coeffs = 1;       // K: SH coefficient rows stored per Gaussian, >= (sh_degree + 1)^2
  float background[3] = {0, 0, 0};
  /// Backward writes the per-pixel absolute sum to dL_dmeans2d instead of the gradient (rule 12). That
  /// buffer feeds only density control's statistics, never an optimiser step.
  bool abs_means2d_grad = false;

  /// Throws geogs::InputError naming the field (additive helper): sh_degree in [0, kMaxShDegree];
  /// sh_coeffs in [(sh_degree + 1)^2, kMaxShCoeffs]; background finite.
  inline void Check() const;
};

inline void CameraParams::Check() const {
  const char* kWhere = "CameraParams";
  auto finite = [](float x) { return x - x == 0.0f; };  // false for NaN and +-inf
  // 32768: far above any camera, and keeps W * H and tile indices well inside int32.
  GEOGS_CHECK_OPTION(kWhere, *this, width, width >= 1 && width <= 32768, "in [1, 32768]");
  GEOGS_CHECK_OPTION(kWhere, *this, height, height >= 1 && height <= 32768, "in [1, 32768]");
  GEOGS_CHECK_OPTION(kWhere, *this, fx, finite(fx) && fx > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(kWhere, *this, fy, finite(fy) && fy > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(kWhere, *this, cx, finite(cx), "finite");
  GEOGS_CHECK_OPTION(kWhere, *this, cy, finite(cy), "finite");
  GEOGS_CHECK_OPTION(kWhere, *this, near_plane, finite(near_plane) && near_plane > 0, "finite and > 0");
  GEOGS_CHECK_OPTION(kWhere, *this, far_plane, far_plane > near_plane, "> near_plane");
  for (int k = 0; k < 12; ++k)
    if (!finite(T_cam_world[k]))
      throwInputError(kWhere, "T_cam_world[" + std::to_string(k) + "]", T_cam_world[k], "must be finite");
  const float* m = T_cam_world;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const float dot = m[4 * i] * m[4 * j] + m[4 * i + 1] * m[4 * j + 1] + m[4 * i + 2] * m[4 * j + 2];
      const float expected = i == j ? 1.0f : 0.0f;
      // 1e-3: a float rotation that went through a few compositions is orthonormal to ~1e-6;
      // anything worse is a scaled/sheared matrix, not a pose.
      if (!(dot - expected <= 1e-3f && expected - dot <= 1e-3f))
        throwInputError(kWhere, "T_cam_world (R R^T)[" + std::to_string(i) + "][" + std::to_string(j) + "]",
                        dot, "must be " + std::to_string(expected) + " +- 1e-3 (R orthonormal)");
    }
  const float det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
                    m[2] * (m[4] * m[9] - m[5] * m[8]);
  if (!(det > 0)) throwInputError(kWhere, "det(T_cam_world R)", det, "must be > 0 (a rotation, not a reflection)");
}

inline void RasterSettings::Check() const {
  const char* kWhere = "RasterSettings";
  GEOGS_CHECK_OPTION(kWhere, *this, sh_degree, sh_degree >= 0 && sh_degree <= kMaxShDegree, "in [0, 3]");
  const int needed = (sh_degree + 1) * (sh_degree + 1);
  GEOGS_CHECK_OPTION(kWhere, *this, sh_coeffs, sh_coeffs >= needed && sh_coeffs <= kMaxShCoeffs,
                     "in [(sh_degree + 1)^2, 16]");
  for (int k = 0; k < 3; ++k)
    if (!(background[k] - background[k] == 0.0f))
      throwInputError(kWhere, "background[" + std::to_string(k) + "]", background[k], "must be finite");
}

/// Inputs. T = float (CUDA, CPU) or double (CPU, gradient checks). Device pointers for CUDA.
template <typename T>
struct GaussianInputs {
  int num_gaussians = 0;          // N
  const T* means = nullptr;       // (N, 3) world frame
  const T* scales = nullptr;      // (N, 3) activated (exp of log-scales), metres
  const T* rotations = nullptr;   // (N, 4) quaternion (w, x, y, z); normalised inside
  const T* opacities = nullptr;   // (N, 1) activated (sigmoid of logits), in (0, 1)
  const T* sh = nullptr;          // (N, K, 3) SH coefficients, DC first; (N, 1, 3) DC only if raw_parameters
  /// CUDA only: the optimiser's own parameter tensors, so that no activation or concatenation runs
  /// outside the kernels. When true, `scales` are log-scales (exp inside), `opacities` are logits
  /// (sigmoid inside), `sh` holds the DC row and `sh_rest` the other K - 1 rows (null iff K = 1), and
  /// every gradient is w.r.t. these raw values (dL/dlog s = dL/ds s, dL/dlogit = dL/do o (1 - o)).
  /// The rules above apply to the activated values unchanged.
  bool raw_parameters = false;
  const T* sh_rest = nullptr;     // (N, K - 1, 3) when raw_parameters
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
  T* dL_dsh = nullptr;            // (N, K, 3); (N, 1, 3) w.r.t. the DC row if inputs.raw_parameters
  T* dL_dmeans2d = nullptr;       // (N, 2) NDC units (see above); may be null
  T* dL_dsh_rest = nullptr;       // (N, K - 1, 3) when inputs.raw_parameters and K > 1
};

// ----------------------------------------------------------------------------------------------
// CPU reference (OpenMP across tiles). Backward recomputes what it needs from the inputs, so the
// only state is the inputs themselves. All output/grad buffers are overwritten (not accumulated).
//  * Precision: T = float or double; every constant above is used at its float value in both
//    (e.g. the double path adds 0.3f, not 0.3), so double differs from float by rounding only.
//  * Buffers: out.color is required; out.depth, out.alpha, out.radii may be null (not written).
//    dout.dL_dcolor is required; dL_ddepth / dL_dalpha may be null (= zero). All GaussianGrads
//    pointers are required except dL_dmeans2d. Culled Gaussians get exact zeros.
//  * Validation: cam.Check(), settings.Check(), and every Gaussian value (finite means, SH and
//    quaternions, scales >= 0, opacities in [0, 1], non-zero quaternion) before any work; throws
//    geogs::InputError naming the Gaussian index, the field and the value.
//  * Threads: results are bitwise independent of the thread count (per-(tile, Gaussian) gradient
//    slots reduced in a fixed order; no atomics). Small problems (< 4096 Gaussians / < 2048
//    tile pairs) run on the calling thread.
//  * Work: each Gaussian visits only the pixels of its tiles inside its alpha >= ~kAlphaMin ellipse
//    (exact per-row spans with a safety margin), front to back per tile; the result is identical to
//    evaluating rule 8 for every pixel of every covered tile.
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

/// Host synchronisations the calling thread's forwardCuda calls have made (one each with Gaussians: the read
/// of the pair count that sizes the sort). Not seen by libtorch's sync accounting (a raw CUDA call), so the
/// mapper's profile adds it. 0 without CUDA kernels.
int64_t cudaHostSyncCount();

/// Returns the state to pass to backwardCuda. geometry/binning/image allocators are called once each.
CudaForwardState forwardCuda(const CameraParams& cam, const RasterSettings& settings,
                             const GaussianInputs<float>& in, const RenderOutputs<float>& out,
                             const BufferAlloc& geometry_alloc, const BufferAlloc& binning_alloc,
                             const BufferAlloc& image_alloc, void* stream);

/// Gradient buffers must be zeroed by the caller (kernels accumulate with atomics where needed).
/// [rastercuda] The CUDA implementation (cuda/rasterizer_backward.cu) in fact overwrites every
/// element of every gradient buffer, like the CPU (culled Gaussians get 0), so zeroing is
/// harmless but not needed; dL_ddepth, dL_dalpha and dL_dmeans2d may be null. Backward keeps its
/// per-Gaussian accumulators in scratch space inside `state.geometry`: do not run two backward
/// passes on one forward state concurrently (sequential repeats are fine). forwardCuda
/// validates cam / settings / pointers on the host (InputError) but not the values in device
/// memory (that would need a device-to-host copy).
void backwardCuda(const CameraParams& cam, const RasterSettings& settings, const GaussianInputs<float>& in,
                  const CudaForwardState& state, const OutputGrads<float>& dout,
                  const GaussianGrads<float>& grads, void* stream);

}  // namespace geogs::raster
