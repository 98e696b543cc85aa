// Device helpers shared by the CUDA forward and backward passes (rasterizer.h, rules 1-12).
// Private to cuda_rasterizer/cuda/: nothing here is part of the public contract.
#pragma once

#include <cuda_runtime.h>

#include <cstdint>
#include <sstream>
#include <stdexcept>

#include "cuda_rasterizer/rasterizer.h"

#define GEOGS_CUDA_CHECK(expr)                                                                  \
  do {                                                                                          \
    const cudaError_t geogs_err_ = (expr);                                                      \
    if (geogs_err_ != cudaSuccess) ::geogs::raster::cuda_detail::throwCuda(#expr, geogs_err_, __FILE__, __LINE__); \
  } while (0)

// After every launch: catches configuration errors without synchronising.
#define GEOGS_CUDA_CHECK_LAUNCH() GEOGS_CUDA_CHECK(cudaGetLastError())

namespace geogs::raster::cuda_detail {

[[noreturn]] inline void throwCuda(const char* expr, cudaError_t err, const char* file, int line) {
  std::ostringstream os;
  os << file << ":" << line << ": " << expr << " failed: " << cudaGetErrorName(err) << " ("
     << cudaGetErrorString(err) << ")";
  throw std::runtime_error(os.str());
}

constexpr int kBlockThreads = kTileSize * kTileSize;  // one thread per pixel of a tile
// Per-Gaussian accumulators: mean2d(2) conic(3) opacity(1) rgb(3) z(1), then the per-pixel absolute sums of the
// mean2d gradient (2), accumulated only with RasterSettings::abs_means2d_grad.
constexpr int kGradScratch = 12;
constexpr int kGradScratchSigned = 10;

// Camera constants the kernels read (passed by value: fits the kernel-parameter space easily).
struct DeviceCamera {
  int width, height, grid_x, grid_y;
  float fx, fy, cx, cy;
  float R[9];  // row-major rotation of T_cam_world
  float t[3];
  float campos[3];  // -R^T t
  float near_plane, far_plane;
  float lim_x_neg, lim_x_pos, lim_y_neg, lim_y_pos;  // rule 4 clamp window of x/z and y/z
};

inline DeviceCamera makeDeviceCamera(const CameraParams& cam) {
  DeviceCamera d{};
  d.width = cam.width;
  d.height = cam.height;
  d.grid_x = (cam.width + kTileSize - 1) / kTileSize;
  d.grid_y = (cam.height + kTileSize - 1) / kTileSize;
  d.fx = cam.fx;
  d.fy = cam.fy;
  d.cx = cam.cx;
  d.cy = cam.cy;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) d.R[3 * r + c] = cam.T_cam_world[4 * r + c];
    d.t[r] = cam.T_cam_world[4 * r + 3];
  }
  for (int c = 0; c < 3; ++c)
    d.campos[c] = -(d.R[c] * d.t[0] + d.R[3 + c] * d.t[1] + d.R[6 + c] * d.t[2]);
  d.near_plane = cam.near_plane;
  d.far_plane = cam.far_plane;
  // Rule 4: the clamp window follows the image borders, widened by 0.15 W (0.15 H) on each side.
  const float W = static_cast<float>(cam.width), H = static_cast<float>(cam.height);
  d.lim_x_neg = (cam.cx + 0.15f * W) / cam.fx;
  d.lim_x_pos = (W - cam.cx + 0.15f * W) / cam.fx;
  d.lim_y_neg = (cam.cy + 0.15f * H) / cam.fy;
  d.lim_y_pos = (H - cam.cy + 0.15f * H) / cam.fy;
  return d;
}

// Single-precision SH constants (rasterizer.h kShC*; rule 9).
__device__ constexpr float kC0 = 0.28209479177387814f;
__device__ constexpr float kC1 = 0.4886025119029199f;
__device__ constexpr float kC2[5] = {1.0925484305920792f, -1.0925484305920792f, 0.31539156525252005f,
                                     -1.0925484305920792f, 0.5462742152960396f};
__device__ constexpr float kC3[7] = {-0.5900435899266435f, 2.890611442640554f, -0.4570457994644658f,
                                     0.3731763325901154f, -0.4570457994644658f, 1.445305721320277f,
                                     -0.5900435899266435f};

/// exp(x) to ~2e-7 relative error even under --use_fast_math (which maps expf to ex2.approx of a
/// rounded x*log2(e), ~5e-7 off for |x| ~ 5). The alpha threshold (rule 8) is a discrete decision;
/// the tighter exp keeps CUDA and the CPU oracle on the same side of it almost always.
__device__ __forceinline__ float accurateExp(float x) {
  constexpr float kLog2eHi = 1.44269502162933349609375f;  // float(log2 e)
  constexpr float kLog2eLo = 1.925963033500011e-8f;       // log2 e - kLog2eHi
  // Explicit _rn intrinsics: no FMA contraction, so forward and backward kernels evaluate the
  // alpha test bit-identically.
  const float t = __fmul_rn(x, kLog2eHi);
  const float err = __fmaf_rn(x, kLog2eLo, __fmaf_rn(x, kLog2eHi, -t));  // exact remainder of x*log2e
  const float r = exp2f(t);
  return __fmaf_rn(r, __fmul_rn(err, 0.69314718055994531f), r);  // r * 2^err ~ r * (1 + err ln 2)
}

/// Rule 8 exponent for pixel offset d = mean2d - pixel, with the conic (A, B, C). Written with
/// _rn intrinsics so that every kernel computes the same bits (see accurateExp).
__device__ __forceinline__ float blendPower(float A, float B, float C, float dx, float dy) {
  const float q = __fadd_rn(__fmul_rn(__fmul_rn(A, dx), dx), __fmul_rn(__fmul_rn(C, dy), dy));
  return __fsub_rn(__fmul_rn(-0.5f, q), __fmul_rn(__fmul_rn(B, dx), dy));
}

/// Rule 8 alpha (before the kAlphaMin test); `raw` receives opacity * G before the clamp.
__device__ __forceinline__ float blendAlpha(float opacity, float power, float& G, float& raw) {
  G = accurateExp(power);
  raw = __fmul_rn(opacity, G);
  // Within 1e-5 (relative) of the kAlphaMin skip threshold -- 30x accurateExp's error -- take the
  // correctly rounded exp (double, then rounded to float: what the CPU's std::exp returns) so
  // that both back-ends take the same skip decision. Rare, so it costs nothing measurable.
  if (fabsf(raw - kAlphaMin) < 1e-5f * kAlphaMin) {
    G = static_cast<float>(exp(static_cast<double>(power)));
    raw = __fmul_rn(opacity, G);
  }
  return fminf(kAlphaMax, raw);
}

// IEEE round-to-nearest arithmetic that nvcc may not contract into FMAs or approximate under
// --use_fast_math (host: plain operators; the host compiler does not contract in ISO C++ mode).
// The projection below is written with these in the evaluation order of the CPU reference
// (Eigen's coefficient-wise products sum three terms as e0 + (e1 + e2)), so that both back-ends
// get bit-identical pixel means and conics. The alpha threshold of rule 8 is a discrete decision
// whose outcome is most sensitive to the mean: one float ulp of u ~ 500 px is 3e-5 px.
__host__ __device__ __forceinline__ float mulRn(float a, float b) {
#ifdef __CUDA_ARCH__
  return __fmul_rn(a, b);
#else
  return a * b;
#endif
}
__host__ __device__ __forceinline__ float addRn(float a, float b) {
#ifdef __CUDA_ARCH__
  return __fadd_rn(a, b);
#else
  return a + b;
#endif
}
__host__ __device__ __forceinline__ float subRn(float a, float b) {
#ifdef __CUDA_ARCH__
  return __fsub_rn(a, b);
#else
  return a - b;
#endif
}
__host__ __device__ __forceinline__ float divRn(float a, float b) {
#ifdef __CUDA_ARCH__
  return __fdiv_rn(a, b);
#else
  return a / b;
#endif
}
__host__ __device__ __forceinline__ float sqrtRn(float a) {
#ifdef __CUDA_ARCH__
  return __fsqrt_rn(a);
#else
  return sqrtf(a);
#endif
}
/// e0 + (e1 + e2) of the products a_k b_k (Eigen's unrolled 3-term reduction).
__host__ __device__ __forceinline__ float dot3Rn(float a0, float b0, float a1, float b1, float a2, float b2) {
  return addRn(mulRn(a0, b0), addRn(mulRn(a1, b1), mulRn(a2, b2)));
}

/// Rule 3: rotation matrix (row-major) of the normalised quaternion (w, x, y, z).
__host__ __device__ __forceinline__ void quatToRot(float w, float x, float y, float z, float* Rq) {
  Rq[0] = subRn(1.f, mulRn(2.f, addRn(mulRn(y, y), mulRn(z, z))));
  Rq[1] = mulRn(2.f, subRn(mulRn(x, y), mulRn(w, z)));
  Rq[2] = mulRn(2.f, addRn(mulRn(x, z), mulRn(w, y)));
  Rq[3] = mulRn(2.f, addRn(mulRn(x, y), mulRn(w, z)));
  Rq[4] = subRn(1.f, mulRn(2.f, addRn(mulRn(x, x), mulRn(z, z))));
  Rq[5] = mulRn(2.f, subRn(mulRn(y, z), mulRn(w, x)));
  Rq[6] = mulRn(2.f, subRn(mulRn(x, z), mulRn(w, y)));
  Rq[7] = mulRn(2.f, addRn(mulRn(y, z), mulRn(w, x)));
  Rq[8] = subRn(1.f, mulRn(2.f, addRn(mulRn(x, x), mulRn(y, y))));
}

/// Real SH basis of 3DGS (rule 9) at the unit direction (x, y, z); out[k] for k < (deg + 1)^2.
__device__ __forceinline__ void shBasis(int deg, float x, float y, float z, float* b) {
  b[0] = kC0;
  if (deg < 1) return;
  b[1] = -kC1 * y;
  b[2] = kC1 * z;
  b[3] = -kC1 * x;
  if (deg < 2) return;
  const float xx = x * x, yy = y * y, zz = z * z;
  b[4] = kC2[0] * x * y;
  b[5] = kC2[1] * y * z;
  b[6] = kC2[2] * (2.f * zz - xx - yy);
  b[7] = kC2[3] * x * z;
  b[8] = kC2[4] * (xx - yy);
  if (deg < 3) return;
  b[9] = kC3[0] * y * (3.f * xx - yy);
  b[10] = kC3[1] * x * y * z;
  b[11] = kC3[2] * y * (4.f * zz - xx - yy);
  b[12] = kC3[3] * z * (2.f * zz - 3.f * xx - 3.f * yy);
  b[13] = kC3[4] * x * (4.f * zz - xx - yy);
  b[14] = kC3[5] * z * (xx - yy);
  b[15] = kC3[6] * x * (xx - 3.f * yy);
}

/// Gradient of sum_k g[k] * basis_k(x, y, z) w.r.t. (x, y, z), the direction components treated
/// as independent (the normalisation is chained by the caller). Derivatives of rule 9's polynomials.
__device__ __forceinline__ void shBasisGradDir(int deg, float x, float y, float z, const float* g,
                                               float* gd) {
  gd[0] = gd[1] = gd[2] = 0.f;
  if (deg < 1) return;
  gd[0] += -kC1 * g[3];
  gd[1] += -kC1 * g[1];
  gd[2] += kC1 * g[2];
  if (deg < 2) return;
  const float xx = x * x, yy = y * y, zz = z * z;
  gd[0] += kC2[0] * y * g[4] - 2.f * kC2[2] * x * g[6] + kC2[3] * z * g[7] + 2.f * kC2[4] * x * g[8];
  gd[1] += kC2[0] * x * g[4] + kC2[1] * z * g[5] - 2.f * kC2[2] * y * g[6] - 2.f * kC2[4] * y * g[8];
  gd[2] += kC2[1] * y * g[5] + 4.f * kC2[2] * z * g[6] + kC2[3] * x * g[7];
  if (deg < 3) return;
  gd[0] += 6.f * kC3[0] * x * y * g[9] + kC3[1] * y * z * g[10] - 2.f * kC3[2] * x * y * g[11] -
           6.f * kC3[3] * x * z * g[12] + kC3[4] * (4.f * zz - 3.f * xx - yy) * g[13] +
           2.f * kC3[5] * x * z * g[14] + kC3[6] * (3.f * xx - 3.f * yy) * g[15];
  gd[1] += kC3[0] * (3.f * xx - 3.f * yy) * g[9] + kC3[1] * x * z * g[10] +
           kC3[2] * (4.f * zz - xx - 3.f * yy) * g[11] - 6.f * kC3[3] * y * z * g[12] -
           2.f * kC3[4] * x * y * g[13] - 2.f * kC3[5] * y * z * g[14] - 6.f * kC3[6] * x * y * g[15];
  gd[2] += kC3[1] * x * y * g[10] + 8.f * kC3[2] * y * z * g[11] +
           kC3[3] * (6.f * zz - 3.f * xx - 3.f * yy) * g[12] + 8.f * kC3[4] * x * z * g[13] +
           kC3[5] * (xx - yy) * g[14];
}

/// Everything rules 1-5 derive from one Gaussian; shared by forward and backward so that both
/// passes see bit-identical geometry.
struct Projected {
  float tc[3];        // point_in_cam
  float u, v;         // projected mean in pixels (rule 1)
  float rx, ry;       // clamped ratios of rule 4
  bool clamp_x, clamp_y;
  float J[6];         // rows [J00 J01 J02; J10 J11 J12]
  float T[6];         // J R (2x3)
  float Rq[9];        // rotation of the normalised quaternion
  float qn[4], qnorm;  // normalised quaternion and |q|
  float Sigma[6];     // 3D covariance: xx xy xz yy yz zz
  float a, b, c;      // 2D covariance incl. low-pass
  float det;
  float A, B, C;      // conic (inverse 2D covariance)
};

/// Scale and opacity as the rules use them, from GaussianInputs' raw or activated values. The raw
/// activations are evaluated in double and rounded once (--use_fast_math would otherwise turn expf into
/// the approximate __expf), so they match torch's float exp / sigmoid to rounding; per Gaussian, not per
/// pixel, so the cost is nil.
__device__ __forceinline__ void activatedScale(const float* s, bool raw, float out[3]) {
  for (int k = 0; k < 3; ++k) out[k] = raw ? static_cast<float>(exp(static_cast<double>(s[k]))) : s[k];
}
__device__ __forceinline__ float activatedOpacity(float o, bool raw) {
  return raw ? static_cast<float>(1.0 / (1.0 + exp(-static_cast<double>(o)))) : o;
}

/// Rules 1-4. Returns false when the Gaussian is culled by depth or a non-positive determinant.
__host__ __device__ __forceinline__ bool projectGaussian(const DeviceCamera& cam, const float* mean, const float* scale,
                                                         const float* rot, Projected& p) {
  const float* R = cam.R;
  for (int r = 0; r < 3; ++r)
    p.tc[r] = addRn(dot3Rn(R[3 * r], mean[0], R[3 * r + 1], mean[1], R[3 * r + 2], mean[2]), cam.t[r]);
  const float z = p.tc[2];
  if (!(z > cam.near_plane) || z > cam.far_plane) return false;
  const float iz = divRn(1.f, z);
  p.u = addRn(mulRn(mulRn(cam.fx, p.tc[0]), iz), cam.cx);
  p.v = addRn(mulRn(mulRn(cam.fy, p.tc[1]), iz), cam.cy);

  const float qw = rot[0], qx = rot[1], qy = rot[2], qz = rot[3];
  p.qnorm = sqrtRn(addRn(addRn(addRn(mulRn(qw, qw), mulRn(qx, qx)), mulRn(qy, qy)), mulRn(qz, qz)));
  p.qn[0] = divRn(qw, p.qnorm);
  p.qn[1] = divRn(qx, p.qnorm);
  p.qn[2] = divRn(qy, p.qnorm);
  p.qn[3] = divRn(qz, p.qnorm);
  quatToRot(p.qn[0], p.qn[1], p.qn[2], p.qn[3], p.Rq);
  // Sigma = M M^T with M = Rq diag(s) (Kerbl et al. 2023 Eq. 6).
  float M[9];
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) M[3 * r + k] = mulRn(p.Rq[3 * r + k], scale[k]);
  auto dotRow = [&](int r0, int r1) {
    return dot3Rn(M[3 * r0], M[3 * r1], M[3 * r0 + 1], M[3 * r1 + 1], M[3 * r0 + 2], M[3 * r1 + 2]);
  };
  p.Sigma[0] = dotRow(0, 0);
  p.Sigma[1] = dotRow(0, 1);
  p.Sigma[2] = dotRow(0, 2);
  p.Sigma[3] = dotRow(1, 1);
  p.Sigma[4] = dotRow(1, 2);
  p.Sigma[5] = dotRow(2, 2);

  // Rule 4: perspective Jacobian at the clamped ratios.
  const float ux = mulRn(p.tc[0], iz), uy = mulRn(p.tc[1], iz);
  p.rx = fminf(fmaxf(ux, -cam.lim_x_neg), cam.lim_x_pos);
  p.ry = fminf(fmaxf(uy, -cam.lim_y_neg), cam.lim_y_pos);
  p.clamp_x = p.rx != ux;
  p.clamp_y = p.ry != uy;
  p.J[0] = mulRn(cam.fx, iz);
  p.J[1] = 0.f;
  p.J[2] = mulRn(mulRn(-cam.fx, p.rx), iz);
  p.J[3] = 0.f;
  p.J[4] = mulRn(cam.fy, iz);
  p.J[5] = mulRn(mulRn(-cam.fy, p.ry), iz);
  for (int r = 0; r < 2; ++r)
    for (int k = 0; k < 3; ++k)
      p.T[3 * r + k] = dot3Rn(p.J[3 * r], R[k], p.J[3 * r + 1], R[3 + k], p.J[3 * r + 2], R[6 + k]);
  // cov2D = (T Sigma) T^T (Kerbl et al. 2023 Eq. 5), the inner product evaluated first.
  const float* S = p.Sigma;
  const float Sg[9] = {S[0], S[1], S[2], S[1], S[3], S[4], S[2], S[4], S[5]};
  float TS[6];
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c)
      TS[3 * r + c] = dot3Rn(p.T[3 * r], Sg[c], p.T[3 * r + 1], Sg[3 + c], p.T[3 * r + 2], Sg[6 + c]);
  p.a = addRn(dot3Rn(TS[0], p.T[0], TS[1], p.T[1], TS[2], p.T[2]), kLowPass);
  p.b = dot3Rn(TS[0], p.T[3], TS[1], p.T[4], TS[2], p.T[5]);
  p.c = addRn(dot3Rn(TS[3], p.T[3], TS[4], p.T[4], TS[5], p.T[5]), kLowPass);
  p.det = subRn(mulRn(p.a, p.c), mulRn(p.b, p.b));
  if (!(p.det > 0.f)) return false;
  const float inv_det = divRn(1.f, p.det);
  p.A = mulRn(p.c, inv_det);
  p.B = mulRn(-p.b, inv_det);
  p.C = mulRn(p.a, inv_det);
  return true;
}

/// Rule 6: the tiles holding a pixel with |px - u| <= radius (and likewise in y):
/// [floor((u - r) / 16), floor((u + r + 16) / 16)) clamped to the grid (not 3DGS getRect's
/// "+ 15", which drops the last tile when frac((u + r) / 16) < 1/16).
__host__ __device__ __forceinline__ void tileRect(const DeviceCamera& cam, float u, float v, float radius_f,
                                                  int2& rect_min, int2& rect_max) {
  constexpr float kTs = static_cast<float>(kTileSize);
  rect_min.x = min(cam.grid_x, max(0, static_cast<int>(floorf((u - radius_f) / kTs))));
  rect_max.x = min(cam.grid_x, max(0, static_cast<int>(floorf((u + radius_f + kTs) / kTs))));
  rect_min.y = min(cam.grid_y, max(0, static_cast<int>(floorf((v - radius_f) / kTs))));
  rect_max.y = min(cam.grid_y, max(0, static_cast<int>(floorf((v + radius_f + kTs) / kTs))));
}

/// Rules 5-6: opacity-aware radius and tile rectangle. Returns the radius (0 = culled).
__host__ __device__ __forceinline__ int screenRadius(const DeviceCamera& cam, const Projected& p, float opacity, float u,
                                            float v, int2& rect_min, int2& rect_max) {
  // Same operation order and rounding as the CPU reference: the radius is ceil() of this value
  // and a +-1 px difference can add a tile column that changes the image.
  const float o255 = mulRn(255.f, opacity);
  if (!(o255 > 1.f)) return 0;
  const float half_diff = mulRn(0.5f, subRn(p.a, p.c));
  const float lambda_max =
      addRn(mulRn(0.5f, addRn(p.a, p.c)), sqrtRn(fmaxf(0.f, addRn(mulRn(half_diff, half_diff), mulRn(p.b, p.b)))));
#ifdef __CUDA_ARCH__
  const float log_o = static_cast<float>(log(static_cast<double>(o255)));  // correctly rounded, as std::log
#else
  const float log_o = logf(o255);
#endif
  const float k = fminf(3.f, sqrtRn(mulRn(2.f, log_o)));
  const float radius_f = ceilf(mulRn(sqrtRn(lambda_max), k));
  tileRect(cam, u, v, radius_f, rect_min, rect_max);
  if (rect_max.x <= rect_min.x || rect_max.y <= rect_min.y) return 0;
  return static_cast<int>(radius_f);
}

// ---------------------------------------------------------------------------------------------
// Buffer layouts. Each state buffer is carved into 256-byte aligned arrays; sizing and pointer
// setup run the same code (`base == nullptr` only measures).
// ---------------------------------------------------------------------------------------------
class Carver {
 public:
  explicit Carver(char* base) : base_(base) {}
  template <typename T>
  T* take(size_t count) {
    offset_ = (offset_ + kAlign - 1) / kAlign * kAlign;
    T* ptr = base_ ? reinterpret_cast<T*>(base_ + offset_) : nullptr;
    offset_ += count * sizeof(T);
    return ptr;
  }
  size_t bytes() const { return offset_ + kAlign; }  // + kAlign: room to align the base itself

 private:
  static constexpr size_t kAlign = 256;
  char* base_;
  size_t offset_ = 0;
};

inline char* alignUp(char* p) {
  const uintptr_t v = reinterpret_cast<uintptr_t>(p);
  return reinterpret_cast<char*>((v + 255) / 256 * 256);
}

struct GeometryState {
  float2* means2d;          // projected mean in pixels
  float4* conic_opacity;    // (A, B, C, opacity)
  float4* rgbd;             // clamped colour and view depth z
  uint8_t* clamped;         // bit c: colour channel c was clamped at 0
  int32_t* radii;
  uint32_t* tiles_touched;
  uint32_t* depth_keys;         // (N) view depth's bits (positive floats order like them); culled: UINT32_MAX
  uint32_t* depth_keys_sorted;  // (N) scratch of the depth sort
  uint32_t* indices;            // (N) 0 .. N-1, the depth sort's input values
  uint32_t* depth_order;        // (N) Gaussian index by depth rank (stable: equal depths by index)
  uint32_t* touched_by_rank;    // (N) tiles_touched[depth_order[r]]
  uint32_t* point_offsets;      // (N) inclusive scan of touched_by_rank: rank r's pairs end there
  float* grad_scratch;          // (N, kGradScratch) backward accumulators
  char* scan_temp;              // cub's temporary storage, shared by the depth sort and the scan
  size_t scan_temp_bytes;

  // Every array but scan_temp (last) has an offset independent of scan_temp_bytes, so backward
  // may carve with scan_temp_bytes = 0.
  static GeometryState carve(char* base, int n, size_t scan_temp_bytes, size_t* total) {
    Carver cv(base);
    GeometryState g{};
    g.means2d = cv.take<float2>(n);
    g.conic_opacity = cv.take<float4>(n);
    g.rgbd = cv.take<float4>(n);
    g.clamped = cv.take<uint8_t>(n);
    g.radii = cv.take<int32_t>(n);
    g.tiles_touched = cv.take<uint32_t>(n);
    g.depth_keys = cv.take<uint32_t>(n);
    g.depth_keys_sorted = cv.take<uint32_t>(n);
    g.indices = cv.take<uint32_t>(n);
    g.depth_order = cv.take<uint32_t>(n);
    g.touched_by_rank = cv.take<uint32_t>(n);
    g.point_offsets = cv.take<uint32_t>(n);
    g.grad_scratch = cv.take<float>(static_cast<size_t>(n) * kGradScratch);
    g.scan_temp = cv.take<char>(scan_temp_bytes);
    g.scan_temp_bytes = scan_temp_bytes;
    if (total) *total = cv.bytes();
    return g;
  }
};

struct BinningState {
  uint32_t* keys_unsorted;  // tile index per pair, pairs in depth order
  uint32_t* keys;
  uint32_t* values_unsorted;
  uint32_t* values;  // Gaussian index per sorted (tile, depth) pair
  char* sort_temp;
  size_t sort_temp_bytes;

  static BinningState carve(char* base, size_t pairs, size_t sort_temp_bytes, size_t* total) {
    Carver cv(base);
    BinningState b{};
    b.keys_unsorted = cv.take<uint32_t>(pairs);
    b.keys = cv.take<uint32_t>(pairs);
    b.values_unsorted = cv.take<uint32_t>(pairs);
    b.values = cv.take<uint32_t>(pairs);
    b.sort_temp = cv.take<char>(sort_temp_bytes);
    b.sort_temp_bytes = sort_temp_bytes;
    if (total) *total = cv.bytes();
    return b;
  }
};

struct ImageState {
  uint2* ranges;         // per tile [begin, end) into the sorted pairs
  uint32_t* n_contrib;   // per pixel: 1 + position (within its tile's range) of the last blended Gaussian
  float* final_T;        // per pixel final transmittance
  uint32_t* max_contrib;  // per tile: max of n_contrib (backward starts there)

  static ImageState carve(char* base, int tiles, int pixels, size_t* total) {
    Carver cv(base);
    ImageState s{};
    s.ranges = cv.take<uint2>(tiles);
    s.n_contrib = cv.take<uint32_t>(pixels);
    s.final_T = cv.take<float>(pixels);
    s.max_contrib = cv.take<uint32_t>(tiles);
    if (total) *total = cv.bytes();
    return s;
  }
};


/// Validates camera, settings and input pointers (throws geogs::InputError naming the field).
void checkCudaInputs(const char* fn, const CameraParams& cam, const RasterSettings& settings,
                     const GaussianInputs<float>& in);

}  // namespace geogs::raster::cuda_detail
