// Fused L1 + D-SSIM loss and fused Adam step (cuda_rasterizer/cuda_ops.h).
//
// SSIM (Wang et al. 2004) per pixel p and channel, with Gaussian-window moments
//   mx = w*x, my = w*y, exx = w*(x^2), eyy = w*(y^2), exy = w*(xy)   (zero padding),
//   sxx = exx - mx^2, syy = eyy - my^2, sxy = exy - mx my,
//   S = (2 mx my + C1)(2 sxy + C2) / ((mx^2 + my^2 + C1)(sxx + syy + C2)) = A1 A2 / (B1 B2).
// Its derivatives w.r.t. the moments (the sigmas expanded, so each moment is an independent input):
//   dS/dmx  = 2 / (B1 B2) * (my (A2 - A1) - mx S (B2 - B1)),
//   dS/dexx = -S / B2,   dS/dexy = 2 A1 / (B1 B2).
// The moments are correlations with the symmetric window, so the gradient w.r.t. the image is
//   dL/dx(q) = (w*gm)(q) + 2 x(q) (w*gxx)(q) + y(q) (w*gxy)(q),
// where gm, gxx, gxy are the per-pixel maps dL/dS * dS/d(moment), zero outside the image.
// Kernel 1 computes moments, S, L1 and the three maps for a 16x16 tile (separable: one horizontal
// pass into shared memory over the tile plus its 5-pixel halo, then a vertical pass); kernel 2
// blurs the maps the same way and writes dL/dimage; a one-thread kernel turns the two double sums
// into the loss.
#include <algorithm>
#include <cmath>
#include <string>

#include "cuda_rasterizer/cuda/raster_common.cuh"
#include "cuda_rasterizer/cuda_ops.h"

namespace geogs::raster {
namespace {

constexpr int kTile = 16;
constexpr int kHalo = kSsimWindow / 2;  // 5
constexpr int kSpan = kTile + 2 * kHalo;  // 26

struct Window {
  float w[kSsimWindow];
};

Window makeWindow() {
  // 1D normalised Gaussian; the 2D window is its outer product (3DGS create_window).
  Window win{};
  double sum = 0.0, tmp[kSsimWindow];
  for (int k = 0; k < kSsimWindow; ++k) {
    const double d = k - kHalo;
    tmp[k] = std::exp(-d * d / (2.0 * kSsimSigma * kSsimSigma));
    sum += tmp[k];
  }
  for (int k = 0; k < kSsimWindow; ++k) win.w[k] = static_cast<float>(tmp[k] / sum);
  return win;
}

struct Workspace {
  double* sums;  // [0] sum |x - y|, [1] sum S
  float* maps;   // (3, C, H, W): gm, gxx, gxy
};

Workspace carveWorkspace(void* base, int c, int h, int w, size_t* total) {
  geogs::raster::cuda_detail::Carver cv(static_cast<char*>(base));
  Workspace ws{};
  ws.sums = cv.take<double>(2);
  ws.maps = cv.take<float>(3 * static_cast<size_t>(c) * h * w);
  if (total) *total = cv.bytes();
  return ws;
}

template <int Q>
__device__ __forceinline__ void loadTile(float (*dst)[kSpan][kSpan], const float* const (&src)[Q], int h, int w,
                                         int x0, int y0, int tid) {
  for (int idx = tid; idx < kSpan * kSpan; idx += kTile * kTile) {
    const int ly = idx / kSpan, lx = idx % kSpan;
    const int gy = y0 - kHalo + ly, gx = x0 - kHalo + lx;
    const bool in = gx >= 0 && gx < w && gy >= 0 && gy < h;
#pragma unroll
    for (int q = 0; q < Q; ++q) dst[q][ly][lx] = in ? src[q][gy * w + gx] : 0.f;
  }
}

__global__ void __launch_bounds__(kTile * kTile)
    ssimForwardKernel(const float* __restrict__ image, const float* __restrict__ target, int channels, int h,
                      int w, Window win, float c1, float c2, float dS_scale, Workspace ws) {
  __shared__ float s_in[2][kSpan][kSpan];
  __shared__ float s_h[5][kSpan][kTile];  // horizontal sums of x, y, xx, yy, xy
  __shared__ double s_red[2][kTile * kTile / 32];
  const int tx = threadIdx.x, ty = threadIdx.y, tid = ty * kTile + tx;
  const int x0 = blockIdx.x * kTile, y0 = blockIdx.y * kTile;
  const int gx = x0 + tx, gy = y0 + ty;
  const bool inside = gx < w && gy < h;
  const size_t plane = static_cast<size_t>(h) * w;
  double l1_sum = 0.0, s_sum = 0.0;

  for (int c = 0; c < channels; ++c) {
    const float* srcs[2] = {image + c * plane, target + c * plane};
    __syncthreads();
    loadTile<2>(s_in, srcs, h, w, x0, y0, tid);
    __syncthreads();
    for (int idx = tid; idx < kSpan * kTile; idx += kTile * kTile) {
      const int ly = idx / kTile, lx = idx % kTile;
      float a[5] = {0.f, 0.f, 0.f, 0.f, 0.f};
#pragma unroll
      for (int k = 0; k < kSsimWindow; ++k) {
        const float x = s_in[0][ly][lx + k], y = s_in[1][ly][lx + k], wk = win.w[k];
        a[0] += wk * x;
        a[1] += wk * y;
        a[2] += wk * x * x;
        a[3] += wk * y * y;
        a[4] += wk * x * y;
      }
#pragma unroll
      for (int q = 0; q < 5; ++q) s_h[q][ly][lx] = a[q];
    }
    __syncthreads();
    if (inside) {
      float m[5] = {0.f, 0.f, 0.f, 0.f, 0.f};
#pragma unroll
      for (int k = 0; k < kSsimWindow; ++k)
#pragma unroll
        for (int q = 0; q < 5; ++q) m[q] += win.w[k] * s_h[q][ty + k][tx];
      const float mx = m[0], my = m[1];
      const float sxx = m[2] - mx * mx, syy = m[3] - my * my, sxy = m[4] - mx * my;
      const float A1 = 2.f * mx * my + c1, A2 = 2.f * sxy + c2;
      const float B1 = mx * mx + my * my + c1, B2 = sxx + syy + c2;
      const float inv_B = 1.f / (B1 * B2);
      const float S = A1 * A2 * inv_B;
      s_sum += S;
      const float x = s_in[0][ty + kHalo][tx + kHalo], y = s_in[1][ty + kHalo][tx + kHalo];
      l1_sum += fabsf(x - y);
      // dL/dS = dS_scale = -lambda / (C H W).
      const size_t o = c * plane + static_cast<size_t>(gy) * w + gx;
      const size_t cp = static_cast<size_t>(channels) * plane;
      ws.maps[o] = dS_scale * 2.f * inv_B * (my * (A2 - A1) - mx * S * (B2 - B1));
      ws.maps[cp + o] = dS_scale * (-S / B2);
      ws.maps[2 * cp + o] = dS_scale * 2.f * A1 * inv_B;
    }
  }
  // Block reduction of the two sums, then one double atomic each.
  for (int off = 16; off > 0; off /= 2) {
    l1_sum += __shfl_xor_sync(0xffffffffu, l1_sum, off);
    s_sum += __shfl_xor_sync(0xffffffffu, s_sum, off);
  }
  if ((tid & 31) == 0) {
    s_red[0][tid / 32] = l1_sum;
    s_red[1][tid / 32] = s_sum;
  }
  __syncthreads();
  if (tid == 0) {
    double a = 0.0, b = 0.0;
    for (int k = 0; k < kTile * kTile / 32; ++k) {
      a += s_red[0][k];
      b += s_red[1][k];
    }
    atomicAdd(&ws.sums[0], a);
    atomicAdd(&ws.sums[1], b);
  }
}

__global__ void __launch_bounds__(kTile * kTile)
    ssimBackwardKernel(const float* __restrict__ image, const float* __restrict__ target, int channels, int h,
                       int w, Window win, float l1_scale, Workspace ws, float* __restrict__ dL_dimage) {
  __shared__ float s_in[3][kSpan][kSpan];
  __shared__ float s_h[3][kSpan][kTile];
  const int tx = threadIdx.x, ty = threadIdx.y, tid = ty * kTile + tx;
  const int x0 = blockIdx.x * kTile, y0 = blockIdx.y * kTile;
  const int gx = x0 + tx, gy = y0 + ty;
  const bool inside = gx < w && gy < h;
  const size_t plane = static_cast<size_t>(h) * w;
  const size_t cp = static_cast<size_t>(channels) * plane;
  for (int c = 0; c < channels; ++c) {
    const float* srcs[3] = {ws.maps + c * plane, ws.maps + cp + c * plane, ws.maps + 2 * cp + c * plane};
    __syncthreads();
    loadTile<3>(s_in, srcs, h, w, x0, y0, tid);
    __syncthreads();
    for (int idx = tid; idx < kSpan * kTile; idx += kTile * kTile) {
      const int ly = idx / kTile, lx = idx % kTile;
      float a[3] = {0.f, 0.f, 0.f};
#pragma unroll
      for (int k = 0; k < kSsimWindow; ++k)
#pragma unroll
        for (int q = 0; q < 3; ++q) a[q] += win.w[k] * s_in[q][ly][lx + k];
#pragma unroll
      for (int q = 0; q < 3; ++q) s_h[q][ly][lx] = a[q];
    }
    __syncthreads();
    if (inside) {
      float b[3] = {0.f, 0.f, 0.f};
#pragma unroll
      for (int k = 0; k < kSsimWindow; ++k)
#pragma unroll
        for (int q = 0; q < 3; ++q) b[q] += win.w[k] * s_h[q][ty + k][tx];
      const size_t o = c * plane + static_cast<size_t>(gy) * w + gx;
      const float x = image[o], y = target[o];
      // d|x - y|/dx = sign(x - y) (0 at x = y, the subgradient torch uses).
      const float l1_grad = x > y ? l1_scale : (x < y ? -l1_scale : 0.f);
      dL_dimage[o] = b[0] + 2.f * x * b[1] + y * b[2] + l1_grad;
    }
  }
}

__global__ void finalizeLossKernel(const double* sums, double count, float lambda, float* loss) {
  const double l1 = sums[0] / count, ssim = sums[1] / count;
  *loss = static_cast<float>((1.0 - lambda) * l1 + lambda * (1.0 - ssim));
}

template <Activation A>
__device__ __forceinline__ float activate(float p) {
  if constexpr (A == Activation::kExp) return expf(p);
  if constexpr (A == Activation::kSigmoid) return 1.f / (1.f + expf(-p));
  return p;
}

template <Activation A>
__device__ __forceinline__ float adamOne(float& p, float g, float& m, float& v, float b1, float b2, float step_size,
                                         float inv_sqrt_bias2, float eps) {
  if constexpr (A == Activation::kExp) g *= expf(p);  // d exp(p) / dp
  if constexpr (A == Activation::kSigmoid) {
    const float s = 1.f / (1.f + expf(-p));
    g *= s * (1.f - s);  // d sigmoid(p) / dp
  }
  m = b1 * m + (1.f - b1) * g;
  v = b2 * v + (1.f - b2) * g * g;
  p -= step_size * m / (sqrtf(v) * inv_sqrt_bias2 + eps);
  return activate<A>(p);
}

template <Activation A, bool kVec4>
__global__ void __launch_bounds__(256)
    adamKernel(float* __restrict__ param, const float* __restrict__ grad, float* __restrict__ m_buf,
               float* __restrict__ v_buf, size_t n, float b1, float b2, float step_size, float inv_sqrt_bias2,
               float eps, float* __restrict__ activated) {
  const size_t stride = static_cast<size_t>(gridDim.x) * blockDim.x;
  if constexpr (kVec4) {
    // 16-byte loads and stores (n % 4 == 0 and all pointers 16-byte aligned, checked by the host).
    for (size_t i = blockIdx.x * static_cast<size_t>(blockDim.x) + threadIdx.x; i < n / 4; i += stride) {
      float4 p = reinterpret_cast<float4*>(param)[i];
      const float4 g = reinterpret_cast<const float4*>(grad)[i];
      float4 m = reinterpret_cast<float4*>(m_buf)[i];
      float4 v = reinterpret_cast<float4*>(v_buf)[i];
      float4 a;
      a.x = adamOne<A>(p.x, g.x, m.x, v.x, b1, b2, step_size, inv_sqrt_bias2, eps);
      a.y = adamOne<A>(p.y, g.y, m.y, v.y, b1, b2, step_size, inv_sqrt_bias2, eps);
      a.z = adamOne<A>(p.z, g.z, m.z, v.z, b1, b2, step_size, inv_sqrt_bias2, eps);
      a.w = adamOne<A>(p.w, g.w, m.w, v.w, b1, b2, step_size, inv_sqrt_bias2, eps);
      reinterpret_cast<float4*>(param)[i] = p;
      reinterpret_cast<float4*>(m_buf)[i] = m;
      reinterpret_cast<float4*>(v_buf)[i] = v;
      if (activated) reinterpret_cast<float4*>(activated)[i] = a;
    }
  } else {
    for (size_t i = blockIdx.x * static_cast<size_t>(blockDim.x) + threadIdx.x; i < n; i += stride) {
      float p = param[i], m = m_buf[i], v = v_buf[i];
      const float a = adamOne<A>(p, grad[i], m, v, b1, b2, step_size, inv_sqrt_bias2, eps);
      param[i] = p;
      m_buf[i] = m;
      v_buf[i] = v;
      if (activated) activated[i] = a;
    }
  }
}

template <Activation A>
void launchAdam(float* param, const float* grad, float* m, float* v, size_t n, float b1, float b2, float step_size,
                float inv_sqrt_bias2, float eps, float* activated, cudaStream_t stream) {
  auto aligned = [](const void* p) { return p == nullptr || reinterpret_cast<uintptr_t>(p) % 16 == 0; };
  const bool vec4 = n % 4 == 0 && aligned(param) && aligned(grad) && aligned(m) && aligned(v) && aligned(activated);
  const size_t work = vec4 ? n / 4 : n;
  // Grid-stride loop over at most 132 SMs x 16 blocks: enough in flight to saturate HBM.
  const unsigned blocks = static_cast<unsigned>(std::min<size_t>((work + 255) / 256, 132 * 16));
  if (blocks == 0) return;
  if (vec4)
    adamKernel<A, true><<<blocks, 256, 0, stream>>>(param, grad, m, v, n, b1, b2, step_size, inv_sqrt_bias2, eps,
                                                    activated);
  else
    adamKernel<A, false><<<blocks, 256, 0, stream>>>(param, grad, m, v, n, b1, b2, step_size, inv_sqrt_bias2, eps,
                                                     activated);
  GEOGS_CUDA_CHECK_LAUNCH();
}

// All groups of one optimiser step travel by value in the kernel's parameter space (a few hundred bytes).
struct AdamGroupsParams {
  AdamGroupArgs g[kMaxAdamGroups];
  float step_size[kMaxAdamGroups];       // lr / (1 - beta1^step)
  float inv_sqrt_bias2[kMaxAdamGroups];  // 1 / sqrt(1 - beta2^step)
};

// blockIdx.y = group; a grid-stride loop over that group's values.
__global__ void __launch_bounds__(256)
    adamGroupsKernel(const AdamGroupsParams p, const uint8_t* __restrict__ visible, float b1, float b2, float eps) {
  const AdamGroupArgs& g = p.g[blockIdx.y];
  const float step_size = p.step_size[blockIdx.y], inv_sqrt_bias2 = p.inv_sqrt_bias2[blockIdx.y];
  const size_t stride = static_cast<size_t>(gridDim.x) * blockDim.x;
  for (size_t i = blockIdx.x * static_cast<size_t>(blockDim.x) + threadIdx.x; i < g.n; i += stride) {
    if (visible && !visible[i / static_cast<size_t>(g.row_width)]) continue;
    float prm = g.param[i], m = g.exp_avg[i], v = g.exp_avg_sq[i];
    adamOne<Activation::kIdentity>(prm, g.grad[i], m, v, b1, b2, step_size, inv_sqrt_bias2, eps);
    g.param[i] = prm;
    g.exp_avg[i] = m;
    g.exp_avg_sq[i] = v;
  }
}

__global__ void __launch_bounds__(256)
    densificationStatsKernel(const float2* __restrict__ grad2d, const int32_t* __restrict__ radii,
                             float* __restrict__ accum, float* __restrict__ denom, float* __restrict__ max_radii,
                             size_t n) {
  const size_t stride = static_cast<size_t>(gridDim.x) * blockDim.x;
  for (size_t i = blockIdx.x * static_cast<size_t>(blockDim.x) + threadIdx.x; i < n; i += stride) {
    const int32_t r = radii[i];
    if (r > 0) {
      const float2 g = grad2d[i];
      accum[i] += sqrtf(g.x * g.x + g.y * g.y);
      denom[i] += 1.f;
    }
    max_radii[i] = fmaxf(max_radii[i], static_cast<float>(r));
  }
}

void checkImage(const char* fn, int channels, int height, int width) {
  const std::string where = std::string(fn);
  if (channels < 1) throwInputError(where, "channels", channels, "must be >= 1");
  if (height < 1 || height > 32768) throwInputError(where, "height", height, "must be in [1, 32768]");
  if (width < 1 || width > 32768) throwInputError(where, "width", width, "must be in [1, 32768]");
}

}  // namespace

size_t l1DssimWorkspaceBytes(int channels, int height, int width) {
  checkImage("l1DssimWorkspaceBytes", channels, height, width);
  size_t total = 0;
  carveWorkspace(nullptr, channels, height, width, &total);
  return total;
}

void l1DssimLossCuda(const float* image, const float* target, int channels, int height, int width,
                     const L1DssimOptions& options, float* loss, float* dL_dimage, void* workspace,
                     void* stream_ptr) {
  options.Check();
  checkImage("l1DssimLossCuda", channels, height, width);
  if (!image || !target || !loss || !workspace)
    throwInputError("l1DssimLossCuda", "image, target, loss and workspace must be non-null device pointers");
  cudaStream_t stream = static_cast<cudaStream_t>(stream_ptr);
  const Workspace ws = carveWorkspace(cuda_detail::alignUp(static_cast<char*>(workspace)), channels, height, width, nullptr);
  const double count = static_cast<double>(channels) * height * width;
  const float lambda = options.lambda_dssim;
  const Window win = makeWindow();
  GEOGS_CUDA_CHECK(cudaMemsetAsync(ws.sums, 0, 2 * sizeof(double), stream));
  const dim3 grid((width + kTile - 1) / kTile, (height + kTile - 1) / kTile), block(kTile, kTile);
  const float dS_scale = static_cast<float>(-lambda / count);  // d loss / d S(p)
  ssimForwardKernel<<<grid, block, 0, stream>>>(image, target, channels, height, width, win, options.c1, options.c2,
                                                dS_scale, ws);
  GEOGS_CUDA_CHECK_LAUNCH();
  finalizeLossKernel<<<1, 1, 0, stream>>>(ws.sums, count, lambda, loss);
  GEOGS_CUDA_CHECK_LAUNCH();
  if (dL_dimage) {
    const float l1_scale = static_cast<float>((1.0 - lambda) / count);
    ssimBackwardKernel<<<grid, block, 0, stream>>>(image, target, channels, height, width, win, l1_scale, ws,
                                                   dL_dimage);
    GEOGS_CUDA_CHECK_LAUNCH();
  }
}

void adamStepCuda(float* param, const float* grad, float* exp_avg, float* exp_avg_sq, size_t n, float lr,
                  int step, Activation activation, float* activated, const AdamOptions& options, void* stream_ptr) {
  options.Check();
  if (step < 1) throwInputError("adamStepCuda", "step", step, "must be >= 1 (count including this step)");
  if (!(lr >= 0.f) || !std::isfinite(lr)) throwInputError("adamStepCuda", "lr", lr, "must be finite and >= 0");
  if (n > 0 && (!param || !grad || !exp_avg || !exp_avg_sq))
    throwInputError("adamStepCuda", "param, grad, exp_avg and exp_avg_sq must be non-null device pointers");
  cudaStream_t stream = static_cast<cudaStream_t>(stream_ptr);
  const double bias1 = 1.0 - std::pow(static_cast<double>(options.beta1), step);
  const double bias2 = 1.0 - std::pow(static_cast<double>(options.beta2), step);
  const float step_size = static_cast<float>(lr / bias1);
  const float inv_sqrt_bias2 = static_cast<float>(1.0 / std::sqrt(bias2));
  const float b1 = options.beta1, b2 = options.beta2, eps = options.eps;
  switch (activation) {
    case Activation::kIdentity:
      launchAdam<Activation::kIdentity>(param, grad, exp_avg, exp_avg_sq, n, b1, b2, step_size, inv_sqrt_bias2, eps,
                                        activated, stream);
      break;
    case Activation::kExp:
      launchAdam<Activation::kExp>(param, grad, exp_avg, exp_avg_sq, n, b1, b2, step_size, inv_sqrt_bias2, eps,
                                   activated, stream);
      break;
    case Activation::kSigmoid:
      launchAdam<Activation::kSigmoid>(param, grad, exp_avg, exp_avg_sq, n, b1, b2, step_size, inv_sqrt_bias2, eps,
                                       activated, stream);
      break;
    default:
      throwInputError("adamStepCuda", "activation", static_cast<int>(activation), "must be kIdentity, kExp or kSigmoid");
  }
}

void adamStepGroupsCuda(const AdamGroupArgs* groups, int num_groups, const uint8_t* visible,
                        const AdamOptions& options, void* stream_ptr) {
  options.Check();
  if (num_groups < 0 || num_groups > kMaxAdamGroups)
    throwInputError("adamStepGroupsCuda", "num_groups", num_groups, "must be in [0, " + std::to_string(kMaxAdamGroups) + "]");
  if (num_groups > 0 && !groups) throwInputError("adamStepGroupsCuda", "groups", "null", "must point at num_groups entries");
  AdamGroupsParams p{};
  size_t most = 0;
  for (int k = 0; k < num_groups; ++k) {
    const AdamGroupArgs& g = groups[k];
    const std::string where = "adamStepGroupsCuda(group " + std::to_string(k) + ")";
    if (g.step < 1) throwInputError(where, "step", g.step, "must be >= 1 (count including this step)");
    if (!(g.lr >= 0.f) || !std::isfinite(g.lr)) throwInputError(where, "lr", g.lr, "must be finite and >= 0");
    if (g.row_width < 1) throwInputError(where, "row_width", g.row_width, "must be >= 1");
    if (g.n % static_cast<size_t>(g.row_width) != 0)
      throwInputError(where, "n", g.n, "must be a multiple of row_width = " + std::to_string(g.row_width));
    if (g.n > 0 && (!g.param || !g.grad || !g.exp_avg || !g.exp_avg_sq))
      throwInputError(where, "param, grad, exp_avg and exp_avg_sq must be non-null device pointers");
    p.g[k] = g;
    // Bias corrections in double on the host, as adamStepCuda and the torch path compute them.
    const double bias1 = 1.0 - std::pow(static_cast<double>(options.beta1), g.step);
    const double bias2 = 1.0 - std::pow(static_cast<double>(options.beta2), g.step);
    p.step_size[k] = static_cast<float>(g.lr / bias1);
    p.inv_sqrt_bias2[k] = static_cast<float>(1.0 / std::sqrt(bias2));
    most = std::max(most, g.n);
  }
  if (most == 0) return;
  const unsigned blocks = static_cast<unsigned>(std::min<size_t>((most + 255) / 256, 132 * 8));
  adamGroupsKernel<<<dim3(blocks, static_cast<unsigned>(num_groups)), 256, 0, static_cast<cudaStream_t>(stream_ptr)>>>(
      p, visible, options.beta1, options.beta2, options.eps);
  GEOGS_CUDA_CHECK_LAUNCH();
}

void densificationStatsCuda(const float* grad2d, const int32_t* radii, float* accum, float* denom, float* max_radii,
                            size_t n, void* stream_ptr) {
  if (n == 0) return;
  if (!grad2d || !radii || !accum || !denom || !max_radii)
    throwInputError("densificationStatsCuda", "grad2d, radii, accum, denom and max_radii must be non-null device pointers");
  if (reinterpret_cast<uintptr_t>(grad2d) % alignof(float2) != 0)
    throwInputError("densificationStatsCuda", "grad2d", "misaligned", "must be 8-byte aligned (rows of two floats)");
  const unsigned blocks = static_cast<unsigned>(std::min<size_t>((n + 255) / 256, 132 * 8));
  densificationStatsKernel<<<blocks, 256, 0, static_cast<cudaStream_t>(stream_ptr)>>>(
      reinterpret_cast<const float2*>(grad2d), radii, accum, denom, max_radii, n);
  GEOGS_CUDA_CHECK_LAUNCH();
}

}  // namespace geogs::raster
