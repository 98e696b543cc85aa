// CUDA forward pass of the Gaussian rasterizer (rasterizer.h rules 1-10).
//
// Pipeline (one host synchronisation: reading the number of tile-Gaussian pairs):
//   1. preprocess: one thread per Gaussian projects it (EWA), computes its opacity-aware radius,
//      tile rectangle and SH colour, and counts the tiles it touches;
//   2. stable radix sort of the Gaussians by view depth (cub, 32-bit keys), then an inclusive prefix sum of
//      their counts in depth order -> each Gaussian's slot range in the pair list;
//   3. duplicate: one thread per pair of the Gaussian's tile rectangle writes its tile index and Gaussian
//      (pairs in depth order); a tile the Gaussian reaches nowhere above kAlphaMin is keyed past every tile
//      (in no tile's list: tile_cull.h);
//   4. stable radix sort of the pairs by tile on the bits the tile count needs (cub): (tile, depth, index);
//   5. per-tile [begin, end) ranges from the sorted keys;
//   6. render: one 16x16 block per tile, Gaussians streamed front to back through shared memory
//      in batches of 256, one thread per pixel.
#include <cub/cub.cuh>

#include <algorithm>
#include <string>

#include "cuda_rasterizer/cuda/raster_common.cuh"
#include "cuda_rasterizer/tile_cull.h"

namespace geogs::raster {
namespace cuda_detail {
namespace {

__global__ void __launch_bounds__(256)
    preprocessKernel(int n, DeviceCamera cam, int sh_degree, int sh_coeffs, const float* __restrict__ means,
                     const float* __restrict__ scales, const float* __restrict__ rotations,
                     const float* __restrict__ opacities, const float* __restrict__ sh, bool raw,
                     const float* __restrict__ sh_rest, GeometryState g, int32_t* __restrict__ out_radii) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  g.radii[i] = 0;
  g.tiles_touched[i] = 0;
  g.depth_keys[i] = 0xFFFFFFFFu;  // culled: last (it has no pairs either way)
  g.indices[i] = static_cast<uint32_t>(i);
  if (out_radii) out_radii[i] = 0;

  float scale[3];
  activatedScale(scales + 3 * i, raw, scale);
  Projected p;
  if (!projectGaussian(cam, means + 3 * i, scale, rotations + 4 * i, p)) return;
  const float opacity = activatedOpacity(opacities[i], raw);
  const float u = p.u, v = p.v;  // rule 1
  int2 rmin, rmax;
  const int radius = screenRadius(cam, p, opacity, u, v, rmin, rmax);
  if (radius == 0) return;

  // Rule 9: colour from SH along the world-frame viewing direction.
  const float* m = means + 3 * i;
  float dir[3] = {m[0] - cam.campos[0], m[1] - cam.campos[1], m[2] - cam.campos[2]};
  const float inv_len = rsqrtf(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
  float basis[kMaxShCoeffs];
  shBasis(sh_degree, dir[0] * inv_len, dir[1] * inv_len, dir[2] * inv_len, basis);
  const int used = (sh_degree + 1) * (sh_degree + 1);
  // Row k of this Gaussian's coefficients: one (N, K, 3) tensor, or the model's DC + rest tensors.
  const float* coeffs = raw ? sh + 3 * static_cast<size_t>(i) : sh + static_cast<size_t>(i) * sh_coeffs * 3;
  // Rows 1.. : the rows after DC in the same tensor, or sh_rest's rows (null when K = 1: never read).
  const float* higher = raw ? (sh_rest ? sh_rest + static_cast<size_t>(i) * (sh_coeffs - 1) * 3 : nullptr) : coeffs + 3;
  float rgb[3] = {0.5f, 0.5f, 0.5f};
#pragma unroll  // constant indices keep basis[] in registers
  for (int k = 0; k < kMaxShCoeffs; ++k) {
    if (k < used) {
      const float* c = k == 0 ? coeffs : higher + 3 * (k - 1);
      rgb[0] += basis[k] * c[0];
      rgb[1] += basis[k] * c[1];
      rgb[2] += basis[k] * c[2];
    }
  }
  uint8_t clamped = 0;
  for (int c = 0; c < 3; ++c) {
    if (rgb[c] < 0.f) {
      clamped |= static_cast<uint8_t>(1u << c);
      rgb[c] = 0.f;
    }
  }

  g.means2d[i] = make_float2(u, v);
  g.conic_opacity[i] = make_float4(p.A, p.B, p.C, opacity);
  g.rgbd[i] = make_float4(rgb[0], rgb[1], rgb[2], p.tc[2]);
  g.clamped[i] = clamped;
  g.radii[i] = radius;
  g.tiles_touched[i] = static_cast<uint32_t>((rmax.x - rmin.x) * (rmax.y - rmin.y));
  g.depth_keys[i] = __float_as_uint(p.tc[2]);  // z > z_near > 0: positive floats order like their bits
  if (out_radii) out_radii[i] = radius;
}

// Rules 6/7, ordered by (tile, depth, index) in two sorts: the Gaussians by depth (a 32-bit sort of N
// keys), then the pairs, emitted in depth order, by tile alone (a stable sort of ceil(log2 tiles) bits). The
// same order as one stable sort of (tile << 32 | depth bits) keys emitted in index order, in 2 radix passes
// over the pairs instead of 6 and half the key bytes.

/// Rank r's slot count: the tiles its Gaussian touches (culled: 0).
__global__ void __launch_bounds__(256)
    gatherTouchedKernel(int n, const uint32_t* __restrict__ depth_order, const uint32_t* __restrict__ tiles_touched,
                        uint32_t* __restrict__ touched_by_rank) {
  const int r = blockIdx.x * blockDim.x + threadIdx.x;
  if (r < n) touched_by_rank[r] = tiles_touched[depth_order[r]];
}

/// One thread per pair (not per Gaussian: a large Gaussian's hundreds of tiles would serialise in one thread
/// while its warp idles): pair p belongs to the first depth rank whose inclusive offset exceeds p, and is the
/// (p - start)-th tile of that Gaussian's rectangle, row by row.
__global__ void __launch_bounds__(256)
    duplicateKernel(int pairs, int n, DeviceCamera cam, GeometryState g, uint32_t* __restrict__ keys,
                    uint32_t* __restrict__ values) {
  // A pair whose tile the Gaussian does not reach above kAlphaMin gets the key `tiles` (after every tile):
  // sorted last and in no tile's range. The rectangle stays the pair layout (so that pairs map to tiles
  // without a per-Gaussian walk); only the render kernels' lists get shorter.
  const int p = blockIdx.x * blockDim.x + threadIdx.x;
  if (p >= pairs) return;
  const uint32_t up = static_cast<uint32_t>(p);
  int lo = 0, hi = n - 1;  // smallest r with point_offsets[r] > p (exists: point_offsets[n - 1] = pairs > p)
  while (lo < hi) {
    const int mid = (lo + hi) >> 1;
    if (g.point_offsets[mid] > up) hi = mid;
    else lo = mid + 1;
  }
  const uint32_t i = g.depth_order[lo];
  const uint32_t j = up - (lo == 0 ? 0u : g.point_offsets[lo - 1]);
  const float2 uv = g.means2d[i];
  int2 rmin, rmax;
  tileRect(cam, uv.x, uv.y, static_cast<float>(g.radii[i]), rmin, rmax);
  const uint32_t w = static_cast<uint32_t>(rmax.x - rmin.x);
  const int tx = rmin.x + static_cast<int>(j % w), ty = rmin.y + static_cast<int>(j / w);
  const float4 co = g.conic_opacity[i];
  const bool reached = !tileBelowAlphaMin(uv.x, uv.y, co.x, co.y, co.z, co.w, tx * kTileSize, ty * kTileSize, kTileSize);
  keys[p] = reached ? static_cast<uint32_t>(ty * cam.grid_x + tx) : static_cast<uint32_t>(cam.grid_x * cam.grid_y);
  values[p] = i;
}

__global__ void __launch_bounds__(256)
    tileRangesKernel(int pairs, uint32_t tiles, const uint32_t* __restrict__ keys, uint2* __restrict__ ranges) {
  const int idx = blockIdx.x * blockDim.x + threadIdx.x;
  if (idx >= pairs) return;
  // Keys >= tiles are the left-out pairs, sorted after every tile: they open and close no range.
  const uint32_t tile = keys[idx];
  const uint32_t prev = idx == 0 ? tiles : keys[idx - 1];
  if (prev != tile) {
    if (tile < tiles) ranges[tile].x = static_cast<uint32_t>(idx);
    if (prev < tiles) ranges[prev].y = static_cast<uint32_t>(idx);
  }
  if (idx == pairs - 1 && tile < tiles) ranges[tile].y = static_cast<uint32_t>(pairs);
}

// Rule 8, front to back. One block per tile, one thread per pixel.
__global__ void __launch_bounds__(kBlockThreads)
    renderForwardKernel(DeviceCamera cam, float3 background, const uint2* __restrict__ ranges,
                        const uint32_t* __restrict__ point_list, const float2* __restrict__ means2d,
                        const float4* __restrict__ conic_opacity, const float4* __restrict__ rgbd,
                        float* __restrict__ out_color, float* __restrict__ out_depth,
                        float* __restrict__ out_alpha, float* __restrict__ final_T,
                        uint32_t* __restrict__ n_contrib, uint32_t* __restrict__ max_contrib) {
  __shared__ float2 s_xy[kBlockThreads];
  __shared__ float4 s_co[kBlockThreads];
  __shared__ float4 s_rgbd[kBlockThreads];
  __shared__ uint32_t s_max_contrib;

  const int tile = blockIdx.y * cam.grid_x + blockIdx.x;
  const int tid = threadIdx.y * kTileSize + threadIdx.x;
  const int px = blockIdx.x * kTileSize + threadIdx.x;
  const int py = blockIdx.y * kTileSize + threadIdx.y;
  const bool inside = px < cam.width && py < cam.height;
  const float pxf = static_cast<float>(px), pyf = static_cast<float>(py);
  if (tid == 0) s_max_contrib = 0;

  const uint2 range = ranges[tile];
  const int total = static_cast<int>(range.y - range.x);
  bool done = !inside;
  float T = 1.f, C0 = 0.f, C1 = 0.f, C2 = 0.f, D = 0.f;
  uint32_t contributor = 0, last = 0;

  for (int base = 0; base < total; base += kBlockThreads) {
    // Whole tile saturated: stop streaming (the barrier also protects the shared batch).
    if (__syncthreads_count(done) == kBlockThreads) break;
    const int fetch = base + tid;
    if (fetch < total) {
      const uint32_t id = point_list[range.x + fetch];
      s_xy[tid] = means2d[id];
      s_co[tid] = conic_opacity[id];
      s_rgbd[tid] = rgbd[id];
    }
    __syncthreads();
    const int batch = min(kBlockThreads, total - base);
    for (int j = 0; !done && j < batch; ++j) {
      ++contributor;
      const float2 xy = s_xy[j];
      const float4 co = s_co[j];
      const float dx = __fsub_rn(xy.x, pxf), dy = __fsub_rn(xy.y, pyf);
      const float power = blendPower(co.x, co.y, co.z, dx, dy);
      if (power > 0.f) continue;
      float G, raw;
      const float alpha = blendAlpha(co.w, power, G, raw);
      if (alpha < kAlphaMin) continue;
      const float test_T = T * (1.f - alpha);
      if (test_T < kTransmittanceMin) {
        done = true;
        continue;
      }
      const float w = alpha * T;
      const float4 c = s_rgbd[j];
      C0 += c.x * w;
      C1 += c.y * w;
      C2 += c.z * w;
      D += c.w * w;
      T = test_T;
      last = contributor;
    }
  }
  if (inside) {
    const int pix = py * cam.width + px;
    const int hw = cam.width * cam.height;
    final_T[pix] = T;
    n_contrib[pix] = last;
    out_color[pix] = C0 + T * background.x;
    out_color[hw + pix] = C1 + T * background.y;
    out_color[2 * hw + pix] = C2 + T * background.z;
    if (out_depth) out_depth[pix] = D;
    if (out_alpha) out_alpha[pix] = 1.f - T;
  }
  // s_max_contrib was initialised before the first barrier of the batch loop; one more barrier
  // covers tiles with no Gaussians at all.
  __syncthreads();
  atomicMax(&s_max_contrib, last);
  __syncthreads();
  if (tid == 0) max_contrib[tile] = s_max_contrib;
}

int bitsFor(uint32_t x) {
  int bits = 0;
  while (bits < 32 && (x >> bits) != 0) ++bits;
  return bits;
}

}  // namespace

thread_local int64_t t_host_syncs = 0;  // see cudaHostSyncCount

void checkCudaInputs(const char* fn, const CameraParams& cam, const RasterSettings& settings,
                     const GaussianInputs<float>& in) {
  cam.Check();
  settings.Check();
  const std::string where = std::string(fn) + ": GaussianInputs";
  if (in.num_gaussians < 0) throwInputError(where, "num_gaussians", in.num_gaussians, "must be >= 0");
  if (in.num_gaussians > 0 &&
      (!in.means || !in.scales || !in.rotations || !in.opacities || !in.sh))
    throwInputError(where, "a device pointer (means/scales/rotations/opacities/sh) is null with num_gaussians = " +
                               std::to_string(in.num_gaussians));
  if (in.raw_parameters && in.num_gaussians > 0 && settings.sh_coeffs > 1 && !in.sh_rest)
    throwInputError(where, "sh_rest", "null", "must point at (N, K - 1, 3) with raw_parameters and sh_coeffs = " +
                                                  std::to_string(settings.sh_coeffs));
}

}  // namespace cuda_detail

int64_t cudaHostSyncCount() { return cuda_detail::t_host_syncs; }

bool cudaKernelsAvailable() {
  int count = 0;
  if (cudaGetDeviceCount(&count) != cudaSuccess) {
    (void)cudaGetLastError();  // clear the sticky "no device" error
    return false;
  }
  return count > 0;
}

CudaForwardState forwardCuda(const CameraParams& cam, const RasterSettings& settings,
                             const GaussianInputs<float>& in, const RenderOutputs<float>& out,
                             const BufferAlloc& geometry_alloc, const BufferAlloc& binning_alloc,
                             const BufferAlloc& image_alloc, void* stream_ptr) {
  using namespace cuda_detail;
  checkCudaInputs("forwardCuda", cam, settings, in);
  if (!out.color) throwInputError("forwardCuda: RenderOutputs", "color is null (required, (3, H, W))");
  cudaStream_t stream = static_cast<cudaStream_t>(stream_ptr);
  const int n = in.num_gaussians;
  const DeviceCamera dcam = makeDeviceCamera(cam);
  const int tiles = dcam.grid_x * dcam.grid_y;
  const int pixels = cam.width * cam.height;

  // Geometry buffer; its cub storage serves the depth sort, then the scan.
  size_t scan_bytes = 0;
  if (n > 0) {
    size_t depth_sort_bytes = 0;
    GEOGS_CUDA_CHECK(cub::DeviceScan::InclusiveSum(nullptr, scan_bytes, static_cast<uint32_t*>(nullptr),
                                                   static_cast<uint32_t*>(nullptr), n, stream));
    GEOGS_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(nullptr, depth_sort_bytes, static_cast<uint32_t*>(nullptr),
                                                     static_cast<uint32_t*>(nullptr), static_cast<uint32_t*>(nullptr),
                                                     static_cast<uint32_t*>(nullptr), n, 0, 32, stream));
    scan_bytes = std::max(scan_bytes, depth_sort_bytes);
  }
  size_t geom_bytes = 0;
  GeometryState::carve(nullptr, n, scan_bytes, &geom_bytes);
  char* geom_base = geometry_alloc(geom_bytes);
  GeometryState geom = GeometryState::carve(alignUp(geom_base), n, scan_bytes, nullptr);

  size_t img_bytes = 0;
  ImageState::carve(nullptr, tiles, pixels, &img_bytes);
  char* img_base = image_alloc(img_bytes);
  ImageState img = ImageState::carve(alignUp(img_base), tiles, pixels, nullptr);

  int num_rendered = 0;
  if (n > 0) {
    preprocessKernel<<<(n + 255) / 256, 256, 0, stream>>>(n, dcam, settings.sh_degree, settings.sh_coeffs,
                                                          in.means, in.scales, in.rotations, in.opacities,
                                                          in.sh, in.raw_parameters, in.sh_rest, geom, out.radii);
    GEOGS_CUDA_CHECK_LAUNCH();
    size_t temp_bytes = scan_bytes;
    GEOGS_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(geom.scan_temp, temp_bytes, geom.depth_keys,
                                                     geom.depth_keys_sorted, geom.indices, geom.depth_order, n, 0,
                                                     32, stream));
    gatherTouchedKernel<<<(n + 255) / 256, 256, 0, stream>>>(n, geom.depth_order, geom.tiles_touched,
                                                             geom.touched_by_rank);
    GEOGS_CUDA_CHECK_LAUNCH();
    temp_bytes = scan_bytes;
    GEOGS_CUDA_CHECK(cub::DeviceScan::InclusiveSum(geom.scan_temp, temp_bytes, geom.touched_by_rank,
                                                   geom.point_offsets, n, stream));
    uint32_t total = 0;
    GEOGS_CUDA_CHECK(cudaMemcpyAsync(&total, geom.point_offsets + (n - 1), sizeof(uint32_t),
                                     cudaMemcpyDeviceToHost, stream));
    GEOGS_CUDA_CHECK(cudaStreamSynchronize(stream));  // the one host sync: sizes the sort buffer
    ++cuda_detail::t_host_syncs;
    if (total > static_cast<uint32_t>(INT32_MAX))
      throw std::runtime_error("forwardCuda: " + std::to_string(total) +
                               " tile-Gaussian pairs exceed the int32 range of CudaForwardState::num_rendered");
    num_rendered = static_cast<int>(total);
  }

  // Binning buffer. Keys <= tiles (tiles: a left-out pair): the sort needs only their bits (11 at 640x480).
  const int end_bit = bitsFor(static_cast<uint32_t>(tiles));
  size_t sort_bytes = 0;
  if (num_rendered > 0)
    GEOGS_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(
        nullptr, sort_bytes, static_cast<uint32_t*>(nullptr), static_cast<uint32_t*>(nullptr),
        static_cast<uint32_t*>(nullptr), static_cast<uint32_t*>(nullptr), num_rendered, 0, end_bit, stream));
  size_t bin_bytes = 0;
  BinningState::carve(nullptr, static_cast<size_t>(num_rendered), sort_bytes, &bin_bytes);
  char* bin_base = binning_alloc(bin_bytes);
  BinningState bin = BinningState::carve(alignUp(bin_base), static_cast<size_t>(num_rendered), sort_bytes, nullptr);

  GEOGS_CUDA_CHECK(cudaMemsetAsync(img.ranges, 0, sizeof(uint2) * tiles, stream));
  if (num_rendered > 0) {
    duplicateKernel<<<(num_rendered + 255) / 256, 256, 0, stream>>>(num_rendered, n, dcam, geom, bin.keys_unsorted,
                                                                    bin.values_unsorted);
    GEOGS_CUDA_CHECK_LAUNCH();
    GEOGS_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(bin.sort_temp, sort_bytes, bin.keys_unsorted, bin.keys,
                                                     bin.values_unsorted, bin.values, num_rendered, 0, end_bit,
                                                     stream));
    tileRangesKernel<<<(num_rendered + 255) / 256, 256, 0, stream>>>(num_rendered, static_cast<uint32_t>(tiles),
                                                                     bin.keys, img.ranges);
    GEOGS_CUDA_CHECK_LAUNCH();
  }

  const dim3 grid(dcam.grid_x, dcam.grid_y), block(kTileSize, kTileSize);
  const float3 bg = make_float3(settings.background[0], settings.background[1], settings.background[2]);
  renderForwardKernel<<<grid, block, 0, stream>>>(dcam, bg, img.ranges, bin.values, geom.means2d,
                                                  geom.conic_opacity, geom.rgbd, out.color, out.depth,
                                                  out.alpha, img.final_T, img.n_contrib, img.max_contrib);
  GEOGS_CUDA_CHECK_LAUNCH();

  CudaForwardState state;
  state.geometry = geom_base;
  state.binning = bin_base;
  state.image = img_base;
  state.num_rendered = num_rendered;
  return state;
}

}  // namespace geogs::raster
