// CUDA backward pass of the Gaussian rasterizer (rasterizer.h rule 11: the exact derivative of
// the forward function with every discrete decision held fixed).
//
//   1. renderBackward: one 16x16 block per tile, one thread per pixel, Gaussians visited back to
//      front (starting at the tile's largest contributor count). All 32 lanes of a warp visit the
//      same Gaussian at the same time, so its ten per-pixel partials (mean2d, conic, opacity,
//      colour, depth) are summed across the warp with a reduce-scatter (16 shuffles for all ten
//      values instead of 50) and ten lanes issue one atomic each, 32x fewer atomics than per pixel.
//   2. gaussianBackward: one thread per Gaussian chains those partials through the conic, the
//      EWA covariance, the Jacobian clamp, the projection, the quaternion normalisation and the
//      SH basis to the inputs, and writes every gradient output (culled Gaussians get zeros).
#include <string>

#include "cuda_rasterizer/cuda/raster_common.cuh"

namespace geogs::raster {
namespace cuda_detail {
namespace {

constexpr unsigned kFullMask = 0xffffffffu;

/// Reduce-scatter of N values across a warp (N a power of two <= 32): afterwards lane l holds the
/// warp-wide sum of v[l % N]. Recursive halving: at each step a lane keeps one half of its values
/// and receives its partner's copy of that half, so N - 1 + log2(32 / N) shuffles in total.
template <int H, int N>
__device__ __forceinline__ void reduceScatterStep(float (&v)[N], int lane) {
  if constexpr (H >= 1) {
    // Bit-select instead of `upper ? v[k] : v[k + H]`, which can become an address select and
    // push the array to local memory.
    const int keep_hi = -static_cast<int>((lane & H) != 0);  // all ones on the upper lane
#pragma unroll
    for (int k = 0; k < H; ++k) {
      const int lo = __float_as_int(v[k]), hi = __float_as_int(v[k + H]);
      const float keep = __int_as_float((hi & keep_hi) | (lo & ~keep_hi));
      const float send = __int_as_float((lo & keep_hi) | (hi & ~keep_hi));
      v[k] = keep + __shfl_xor_sync(kFullMask, send, H);
    }
    reduceScatterStep<H / 2, N>(v, lane);
  }
}

/// Reduce-scatter of N values across a warp (N a power of two <= 32): afterwards lane l holds the
/// warp-wide sum of v[l % N]. Recursive halving: at each step a lane keeps one half of its values
/// and receives its partner's copy of that half, so N - 1 + log2(32 / N) shuffles in total.
template <int N>
__device__ __forceinline__ float warpReduceScatter(float (&v)[N], int lane) {
  reduceScatterStep<N / 2, N>(v, lane);
#pragma unroll
  for (int m = N; m < 32; m *= 2) v[0] += __shfl_xor_sync(kFullMask, v[0], m);
  return v[0];
}

__global__ void __launch_bounds__(kBlockThreads)
    renderBackwardKernel(DeviceCamera cam, float3 background, const uint2* __restrict__ ranges,
                         const uint32_t* __restrict__ point_list, const float2* __restrict__ means2d,
                         const float4* __restrict__ conic_opacity, const float4* __restrict__ rgbd,
                         const float* __restrict__ final_T, const uint32_t* __restrict__ n_contrib,
                         const uint32_t* __restrict__ max_contrib, const float* __restrict__ dL_dcolor,
                         const float* __restrict__ dL_ddepth, const float* __restrict__ dL_dalpha,
                         bool abs_grad, float* __restrict__ scratch) {
  __shared__ uint32_t s_id[kBlockThreads];
  __shared__ float2 s_xy[kBlockThreads];
  __shared__ float4 s_co[kBlockThreads];
  __shared__ float4 s_rgbd[kBlockThreads];

  const int tile = blockIdx.y * cam.grid_x + blockIdx.x;
  const int tid = threadIdx.y * kTileSize + threadIdx.x;
  const int lane = tid & 31;
  const int px = blockIdx.x * kTileSize + threadIdx.x;
  const int py = blockIdx.y * kTileSize + threadIdx.y;
  const bool inside = px < cam.width && py < cam.height;
  const float pxf = static_cast<float>(px), pyf = static_cast<float>(py);
  const uint2 range = ranges[tile];
  const int total = static_cast<int>(min(max_contrib[tile], range.y - range.x));

  const int pix = py * cam.width + px;
  const int hw = cam.width * cam.height;
  float T_final = 1.f, dC0 = 0.f, dC1 = 0.f, dC2 = 0.f, dD = 0.f, dA = 0.f;
  int last = 0;
  if (inside) {
    T_final = final_T[pix];
    last = static_cast<int>(n_contrib[pix]);
    dC0 = dL_dcolor[pix];
    dC1 = dL_dcolor[hw + pix];
    dC2 = dL_dcolor[2 * hw + pix];
    if (dL_ddepth) dD = dL_ddepth[pix];
    if (dL_dalpha) dA = dL_dalpha[pix];
  }
  // Background and alpha output both depend on T_final = prod (1 - alpha_j):
  // dT_final/dalpha_i = -T_final / (1 - alpha_i).
  const float final_term = T_final * (dA - (background.x * dC0 + background.y * dC1 + background.z * dC2));
  float T = T_final;
  float acc0 = 0.f, acc1 = 0.f, acc2 = 0.f, accD = 0.f;  // blended colour/depth behind the current Gaussian

  const int batches = (total + kBlockThreads - 1) / kBlockThreads;
  for (int b = batches - 1; b >= 0; --b) {
    const int base = b * kBlockThreads;
    __syncthreads();  // previous batch fully consumed
    const int fetch = base + tid;
    if (fetch < total) {
      const uint32_t id = point_list[range.x + fetch];
      s_id[tid] = id;
      s_xy[tid] = means2d[id];
      s_co[tid] = conic_opacity[id];
      s_rgbd[tid] = rgbd[id];
    }
    __syncthreads();
    const int batch = min(kBlockThreads, total - base);
    for (int j = batch - 1; j >= 0; --j) {
      const int pos = base + j;  // 0-based position in the tile's list; contributor number pos + 1
      const float2 xy = s_xy[j];
      const float4 co = s_co[j];
      const float dx = __fsub_rn(xy.x, pxf), dy = __fsub_rn(xy.y, pyf);
      const float power = blendPower(co.x, co.y, co.z, dx, dy);
      float G, raw;
      const float alpha = blendAlpha(co.w, power, G, raw);
      const bool valid = pos < last && !(power > 0.f) && !(alpha < kAlphaMin);
      if (!__any_sync(kFullMask, valid)) continue;

      float v[16];
#pragma unroll
      for (int k = 0; k < 16; ++k) v[k] = 0.f;
      if (valid) {
        const float one_minus = 1.f - alpha;
        T = T / one_minus;  // transmittance in front of this Gaussian
        const float w = alpha * T;
        const float4 c = s_rgbd[j];
        v[6] = w * dC0;
        v[7] = w * dC1;
        v[8] = w * dC2;
        v[9] = w * dD;
        const float dL_dal = T * ((c.x - acc0) * dC0 + (c.y - acc1) * dC1 + (c.z - acc2) * dC2 +
                                  (c.w - accD) * dD) +
                             final_term / one_minus;
        acc0 = alpha * c.x + one_minus * acc0;
        acc1 = alpha * c.y + one_minus * acc1;
        acc2 = alpha * c.z + one_minus * acc2;
        accD = alpha * c.w + one_minus * accD;
        if (!(raw > kAlphaMax)) {  // the clamp makes alpha constant (rule 11)
          v[5] = G * dL_dal;
          const float dpow = raw * dL_dal;  // d alpha / d power = opacity * G
          v[0] = dpow * (-co.x * dx - co.y * dy);
          v[1] = dpow * (-co.y * dx - co.z * dy);
          v[2] = -0.5f * dx * dx * dpow;
          v[3] = -dx * dy * dpow;
          v[4] = -0.5f * dy * dy * dpow;
          v[10] = fabsf(v[0]);  // this pixel's share, before the warp sums the pixels (rule 12, absolute)
          v[11] = fabsf(v[1]);
        }
      }
      const float sum = warpReduceScatter<16>(v, lane);
      if (lane < (abs_grad ? kGradScratch : kGradScratchSigned))
        atomicAdd(&scratch[static_cast<size_t>(s_id[j]) * kGradScratch + lane], sum);
    }
  }
}

/// Gradients of one rendered Gaussian; `sh_row` holds its K x 3 coefficients on entry and its
/// SH gradients on exit.
__device__ __forceinline__ void gaussianBackwardOne(int i, const DeviceCamera& cam, int sh_degree, int sh_coeffs,
                                                    const float* __restrict__ means, const float* __restrict__ scales,
                                                    const float* __restrict__ rotations, bool raw,
                                                    const float4* __restrict__ conic_opacity,
                                                    const uint8_t* __restrict__ clamped,
                                                    const float* __restrict__ scratch, float* sh_row,
                                                    float* __restrict__ dL_dmeans, float* __restrict__ dL_dscales,
                                                    float* __restrict__ dL_drotations,
                                                    float* __restrict__ dL_dopacities,
                                                    float* __restrict__ dL_dmeans2d, bool abs_grad) {
  const float* acc = scratch + static_cast<size_t>(i) * kGradScratch;
  const float g_u = acc[0], g_v = acc[1];
  const float gA = acc[2], gB = acc[3], gC = acc[4];
  float g_rgb[3] = {acc[6], acc[7], acc[8]};
  const float g_z_render = acc[9];
  // Raw logits: d sigmoid / d logit = o (1 - o), with o the opacity the forward pass used.
  const float o = conic_opacity[i].w;
  dL_dopacities[i] = raw ? acc[5] * o * (1.f - o) : acc[5];
  // Rule 12: NDC units, d u_ndc / d u = 2 / W.
  if (dL_dmeans2d) {
    dL_dmeans2d[2 * i] = (abs_grad ? acc[10] : g_u) * 0.5f * static_cast<float>(cam.width);
    dL_dmeans2d[2 * i + 1] = (abs_grad ? acc[11] : g_v) * 0.5f * static_cast<float>(cam.height);
  }

  const float* m = means + 3 * i;
  float s[3];
  activatedScale(scales + 3 * i, raw, s);
  Projected p;
  projectGaussian(cam, m, s, rotations + 4 * i, p);  // recomputes exactly what forward saw
  const float z = p.tc[2], iz = 1.f / z, iz2 = iz * iz;

  // Conic = inverse(cov2D). With Gm the gradient w.r.t. the symmetric conic matrix
  // ([[gA, gB/2], [gB/2, gC]]: B appears twice in d^T Conic d), d(inv X) = -inv X dX inv X gives
  // Gcov = -Conic Gm Conic.
  const float A = p.A, B = p.B, C = p.C;
  const float gm01 = 0.5f * gB;
  // P = Conic * Gm
  const float P00 = A * gA + B * gm01, P01 = A * gm01 + B * gC;
  const float P10 = B * gA + C * gm01, P11 = B * gm01 + C * gC;
  const float Gc00 = -(P00 * A + P01 * B);
  const float Gc01 = -(P00 * B + P01 * C);
  const float Gc11 = -(P10 * B + P11 * C);
  // cov2D = T Sigma T^T (+ low-pass, constant): GSigma = T^T Gc T, GT = 2 Gc T Sigma.
  const float* Tm = p.T;
  const float* S = p.Sigma;
  const float Sg[9] = {S[0], S[1], S[2], S[1], S[3], S[4], S[2], S[4], S[5]};
  float GS[9];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      GS[3 * r + c] = Tm[r] * (Gc00 * Tm[c] + Gc01 * Tm[3 + c]) + Tm[3 + r] * (Gc01 * Tm[c] + Gc11 * Tm[3 + c]);
  float TS[6];
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c)
      TS[3 * r + c] = Tm[3 * r] * Sg[c] + Tm[3 * r + 1] * Sg[3 + c] + Tm[3 * r + 2] * Sg[6 + c];
  float GT[6];
  for (int c = 0; c < 3; ++c) {
    GT[c] = 2.f * (Gc00 * TS[c] + Gc01 * TS[3 + c]);
    GT[3 + c] = 2.f * (Gc01 * TS[c] + Gc11 * TS[3 + c]);
  }
  // T = J R: GJ = GT R^T (only J00, J02, J11, J12 are non-zero functions of t_c).
  const float* R = cam.R;
  auto gj = [&](int r, int k) { return GT[3 * r] * R[3 * k] + GT[3 * r + 1] * R[3 * k + 1] + GT[3 * r + 2] * R[3 * k + 2]; };
  const float GJ00 = gj(0, 0), GJ02 = gj(0, 2), GJ11 = gj(1, 1), GJ12 = gj(1, 2);

  // dL/dt_c. J00 = fx/z, J11 = fy/z, J02 = -fx rx / z, J12 = -fy ry / z with rx = clamp(x/z):
  // dJ02/dz = fx rx / z^2 - (fx / z) drx/dz, drx/dz = -x / z^2 unless clamped (then 0).
  float g_tc[3] = {0.f, 0.f, 0.f};
  const float drx_dx = p.clamp_x ? 0.f : iz, drx_dz = p.clamp_x ? 0.f : -p.tc[0] * iz2;
  const float dry_dy = p.clamp_y ? 0.f : iz, dry_dz = p.clamp_y ? 0.f : -p.tc[1] * iz2;
  g_tc[0] += GJ02 * (-cam.fx * iz) * drx_dx;
  g_tc[1] += GJ12 * (-cam.fy * iz) * dry_dy;
  g_tc[2] += GJ00 * (-cam.fx * iz2) + GJ11 * (-cam.fy * iz2) +
             GJ02 * (cam.fx * p.rx * iz2 - cam.fx * iz * drx_dz) + GJ12 * (cam.fy * p.ry * iz2 - cam.fy * iz * dry_dz);
  // Projection u = fx x / z + cx, v = fy y / z + cy (rule 1), and the blended depth z.
  g_tc[0] += g_u * cam.fx * iz;
  g_tc[1] += g_v * cam.fy * iz;
  g_tc[2] += -g_u * cam.fx * p.tc[0] * iz2 - g_v * cam.fy * p.tc[1] * iz2 + g_z_render;
  float g_mean[3];
  for (int k = 0; k < 3; ++k) g_mean[k] = R[k] * g_tc[0] + R[3 + k] * g_tc[1] + R[6 + k] * g_tc[2];

  // Sigma = M M^T, M = Rq diag(s): GM = 2 GSigma M; ds_k = sum_r GM_rk Rq_rk; GRq_rk = GM_rk s_k.
  float GRq[9];
  float g_s[3] = {0.f, 0.f, 0.f};
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) {
      float gm = 0.f;
      for (int c = 0; c < 3; ++c) gm += GS[3 * r + c] * p.Rq[3 * c + k] * s[k];
      gm *= 2.f;
      g_s[k] += gm * p.Rq[3 * r + k];
      GRq[3 * r + k] = gm * s[k];
    }
  // Raw log-scales: d exp(l) / dl = s.
  for (int k = 0; k < 3; ++k) dL_dscales[3 * i + k] = raw ? g_s[k] * s[k] : g_s[k];
  // Rule 3's rotation matrix differentiated w.r.t. the normalised (w, x, y, z).
  const float w = p.qn[0], x = p.qn[1], y = p.qn[2], zq = p.qn[3];
  const float* G = GRq;
  float gq[4];
  gq[0] = 2.f * (-zq * G[1] + y * G[2] + zq * G[3] - x * G[5] - y * G[6] + x * G[7]);
  gq[1] = 2.f * (y * G[1] + zq * G[2] + y * G[3] - 2.f * x * G[4] - w * G[5] + zq * G[6] + w * G[7] - 2.f * x * G[8]);
  gq[2] = 2.f * (-2.f * y * G[0] + x * G[1] + w * G[2] + x * G[3] + zq * G[5] - w * G[6] + zq * G[7] - 2.f * y * G[8]);
  gq[3] = 2.f * (-2.f * zq * G[0] - w * G[1] + x * G[2] + w * G[3] - 2.f * zq * G[4] + y * G[5] + x * G[6] + y * G[7]);
  // Normalisation qn = q / |q|: dL/dq = (I - qn qn^T) dL/dqn / |q|.
  const float qdot = w * gq[0] + x * gq[1] + y * gq[2] + zq * gq[3];
  const float inv_qnorm = 1.f / p.qnorm;
  for (int k = 0; k < 4; ++k) dL_drotations[4 * i + k] = (gq[k] - p.qn[k] * qdot) * inv_qnorm;

  // SH (rule 9): clamped channels pass no gradient.
  const uint8_t cl = clamped[i];
  for (int c = 0; c < 3; ++c)
    if (cl & (1u << c)) g_rgb[c] = 0.f;
  float dir[3] = {m[0] - cam.campos[0], m[1] - cam.campos[1], m[2] - cam.campos[2]};
  const float inv_len = rsqrtf(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
  const float dn[3] = {dir[0] * inv_len, dir[1] * inv_len, dir[2] * inv_len};
  float basis[kMaxShCoeffs];
  shBasis(sh_degree, dn[0], dn[1], dn[2], basis);
  const int used = (sh_degree + 1) * (sh_degree + 1);
  float g_basis[kMaxShCoeffs];
#pragma unroll  // constant indices keep basis / g_basis in registers
  for (int k = 0; k < kMaxShCoeffs; ++k) {
    g_basis[k] = 0.f;
    if (k < used) {
      // Read the coefficients before the row is overwritten with their gradients.
      g_basis[k] = g_rgb[0] * sh_row[3 * k] + g_rgb[1] * sh_row[3 * k + 1] + g_rgb[2] * sh_row[3 * k + 2];
      sh_row[3 * k] = g_rgb[0] * basis[k];
      sh_row[3 * k + 1] = g_rgb[1] * basis[k];
      sh_row[3 * k + 2] = g_rgb[2] * basis[k];
    }
  }
  for (int k = 3 * used; k < 3 * sh_coeffs; ++k) sh_row[k] = 0.f;
  if (sh_degree > 0) {
    float gd[3];
    shBasisGradDir(sh_degree, dn[0], dn[1], dn[2], g_basis, gd);
    // dn = dir / |dir|: dL/ddir = (I - dn dn^T) dL/ddn / |dir|; d dir / d mean = I.
    const float dd = dn[0] * gd[0] + dn[1] * gd[1] + dn[2] * gd[2];
    for (int k = 0; k < 3; ++k) g_mean[k] += (gd[k] - dn[k] * dd) * inv_len;
  }
  for (int k = 0; k < 3; ++k) dL_dmeans[3 * i + k] = g_mean[k];
}


// 128 threads: four warps x 32 rows x 49 floats of SH staging = 25 KB of static shared memory
// (256 threads would exceed the 48 KB static limit).
constexpr int kGaussThreads = 128;
constexpr int kShStride = 3 * kMaxShCoeffs + 1;  // 49 floats: an odd row stride is bank-conflict free

/// Per-Gaussian chain rule. The (N, K, 3) SH rows of a warp's 32 consecutive Gaussians form one
/// contiguous block; it is read and written through shared memory so that global accesses are
/// coalesced (a thread-per-row access pattern would issue 32 scattered 4-byte accesses each).
__global__ void __launch_bounds__(kGaussThreads)
    gaussianBackwardKernel(int n, DeviceCamera cam, int sh_degree, int sh_coeffs, const float* __restrict__ means,
                           const float* __restrict__ scales, const float* __restrict__ rotations,
                           const float* __restrict__ sh, bool raw, const float* __restrict__ sh_rest,
                           const int32_t* __restrict__ radii, const float4* __restrict__ conic_opacity,
                           const uint8_t* __restrict__ clamped, const float* __restrict__ scratch,
                           float* __restrict__ dL_dmeans, float* __restrict__ dL_dscales,
                           float* __restrict__ dL_drotations, float* __restrict__ dL_dopacities,
                           float* __restrict__ dL_dsh, float* __restrict__ dL_dsh_rest,
                           float* __restrict__ dL_dmeans2d, bool abs_grad) {
  __shared__ float s_sh[kGaussThreads / 32][32 * kShStride];
  const int lane = threadIdx.x & 31;
  const int warp_base = blockIdx.x * kGaussThreads + (threadIdx.x & ~31);
  if (warp_base >= n) return;  // uniform per warp
  const int row = 3 * sh_coeffs;
  const int count = min(32, n - warp_base);
  float* stage = s_sh[threadIdx.x >> 5];
  // Raw layout: the DC rows (3 floats each) and the rest rows (row - 3 each) are two contiguous blocks.
  const int rest_row = row - 3;
  if (!raw) {
    const float* sh_block = sh + static_cast<size_t>(warp_base) * row;
    for (int idx = lane; idx < count * row; idx += 32) stage[(idx / row) * kShStride + idx % row] = sh_block[idx];
  } else {
    const float* dc_block = sh + static_cast<size_t>(warp_base) * 3;
    for (int idx = lane; idx < count * 3; idx += 32) stage[(idx / 3) * kShStride + idx % 3] = dc_block[idx];
    if (rest_row > 0) {
      const float* rest_block = sh_rest + static_cast<size_t>(warp_base) * rest_row;
      for (int idx = lane; idx < count * rest_row; idx += 32)
        stage[(idx / rest_row) * kShStride + 3 + idx % rest_row] = rest_block[idx];
    }
  }
  __syncwarp();
  float* my_sh = stage + lane * kShStride;  // this Gaussian's coefficients, then its gradients
  const int i = warp_base + lane;
  if (i < n) {
    if (radii[i] == 0) {
      for (int k = 0; k < 3; ++k) dL_dmeans[3 * i + k] = dL_dscales[3 * i + k] = 0.f;
      for (int k = 0; k < 4; ++k) dL_drotations[4 * i + k] = 0.f;
      dL_dopacities[i] = 0.f;
      for (int k = 0; k < row; ++k) my_sh[k] = 0.f;
      if (dL_dmeans2d) dL_dmeans2d[2 * i] = dL_dmeans2d[2 * i + 1] = 0.f;
    } else {
      gaussianBackwardOne(i, cam, sh_degree, sh_coeffs, means, scales, rotations, raw, conic_opacity, clamped,
                          scratch, my_sh, dL_dmeans, dL_dscales, dL_drotations, dL_dopacities, dL_dmeans2d,
                          abs_grad);
    }
  }
  __syncwarp();
  if (!raw) {
    float* g_block = dL_dsh + static_cast<size_t>(warp_base) * row;
    for (int idx = lane; idx < count * row; idx += 32) g_block[idx] = stage[(idx / row) * kShStride + idx % row];
  } else {
    float* dc_block = dL_dsh + static_cast<size_t>(warp_base) * 3;
    for (int idx = lane; idx < count * 3; idx += 32) dc_block[idx] = stage[(idx / 3) * kShStride + idx % 3];
    if (rest_row > 0) {
      float* rest_block = dL_dsh_rest + static_cast<size_t>(warp_base) * rest_row;
      for (int idx = lane; idx < count * rest_row; idx += 32)
        rest_block[idx] = stage[(idx / rest_row) * kShStride + 3 + idx % rest_row];
    }
  }
}
}  // namespace
}  // namespace cuda_detail

void backwardCuda(const CameraParams& cam, const RasterSettings& settings, const GaussianInputs<float>& in,
                  const CudaForwardState& state, const OutputGrads<float>& dout,
                  const GaussianGrads<float>& grads, void* stream_ptr) {
  using namespace cuda_detail;
  checkCudaInputs("backwardCuda", cam, settings, in);
  const int n = in.num_gaussians;
  if (!dout.dL_dcolor) throwInputError("backwardCuda: OutputGrads", "dL_dcolor is null (required, (3, H, W))");
  if (n > 0 && (!grads.dL_dmeans || !grads.dL_dscales || !grads.dL_drotations || !grads.dL_dopacities || !grads.dL_dsh))
    throwInputError("backwardCuda: GaussianGrads",
                    "a gradient pointer (means/scales/rotations/opacities/sh) is null with num_gaussians = " +
                        std::to_string(n));
  if (n > 0 && in.raw_parameters && settings.sh_coeffs > 1 && !grads.dL_dsh_rest)
    throwInputError("backwardCuda: GaussianGrads", "dL_dsh_rest", "null",
                    "must point at (N, K - 1, 3) with raw_parameters and sh_coeffs = " +
                        std::to_string(settings.sh_coeffs));
  if (!state.geometry || !state.image || state.num_rendered < 0)
    throwInputError("backwardCuda: CudaForwardState", "geometry/image buffers missing: pass forwardCuda's state");
  if (n == 0) return;
  cudaStream_t stream = static_cast<cudaStream_t>(stream_ptr);
  const DeviceCamera dcam = makeDeviceCamera(cam);
  const int tiles = dcam.grid_x * dcam.grid_y;
  const int pixels = cam.width * cam.height;
  // The state buffers are the caller's; backward reuses the geometry buffer's scratch region.
  GeometryState geom = GeometryState::carve(alignUp(const_cast<char*>(state.geometry)), n, 0, nullptr);
  BinningState bin = BinningState::carve(alignUp(const_cast<char*>(state.binning)),
                                         static_cast<size_t>(state.num_rendered), 0, nullptr);
  ImageState img = ImageState::carve(alignUp(const_cast<char*>(state.image)), tiles, pixels, nullptr);

  GEOGS_CUDA_CHECK(cudaMemsetAsync(geom.grad_scratch, 0, sizeof(float) * kGradScratch * static_cast<size_t>(n), stream));
  if (state.num_rendered > 0) {
    const dim3 grid(dcam.grid_x, dcam.grid_y), block(kTileSize, kTileSize);
    const float3 bg = make_float3(settings.background[0], settings.background[1], settings.background[2]);
    renderBackwardKernel<<<grid, block, 0, stream>>>(dcam, bg, img.ranges, bin.values, geom.means2d,
                                                     geom.conic_opacity, geom.rgbd, img.final_T, img.n_contrib,
                                                     img.max_contrib, dout.dL_dcolor, dout.dL_ddepth,
                                                     dout.dL_dalpha, settings.abs_means2d_grad,
                                                     geom.grad_scratch);
    GEOGS_CUDA_CHECK_LAUNCH();
  }
  gaussianBackwardKernel<<<(n + kGaussThreads - 1) / kGaussThreads, kGaussThreads, 0, stream>>>(
      n, dcam, settings.sh_degree, settings.sh_coeffs, in.means, in.scales, in.rotations, in.sh, in.raw_parameters,
      in.sh_rest, geom.radii, geom.conic_opacity, geom.clamped, geom.grad_scratch, grads.dL_dmeans, grads.dL_dscales,
      grads.dL_drotations, grads.dL_dopacities, grads.dL_dsh, grads.dL_dsh_rest, grads.dL_dmeans2d,
      settings.abs_means2d_grad);
  GEOGS_CUDA_CHECK_LAUNCH();
}

}  // namespace geogs::raster
