// Exact k-nearest-neighbour mean squared distances (cuda_rasterizer/cuda_ops.h), by brute force.
//
// One thread per query; the block stages the points through shared memory in tiles and every thread scans
// each tile, keeping its `want` smallest squared distances ascending in registers/local memory (insertion,
// entered only when a distance beats the current worst). The arithmetic is that of the host searches in
// gaussian_mapper/initialization.cpp (nanoflann's L2_Simple_Adaptor<float>): d2 = 0 + dx*dx + dy*dy [+ dz*dz] in
// float, each operation rounded on its own (the _rn intrinsics: no fused multiply-add, whatever the flags),
// and the kept distances summed ascending in double. The k smallest distances of a point are one multiset
// whatever the scan order, so the results equal the host's bit for bit. O(n^2) work: the seeding and
// ED-footprint clouds hold 10^3 - 10^5 points (the caller keeps larger ones on the host grid).
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "cuda_rasterizer/cuda/raster_common.cuh"
#include "cuda_rasterizer/cuda_ops.h"

namespace geogs::raster {
namespace {

constexpr int kKnnBlock = 128;  // queries per block
constexpr int kKnnTile = 512;   // points staged per shared-memory tile

template <int Dim>
__global__ void knnMeanSquaredKernel(const float* __restrict__ points,  // (n, Dim)
                                     int n, int want,
                                     double* __restrict__ out) {         // (n)
  __shared__ float tile[kKnnTile * Dim];
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  float q[Dim];
  for (int d = 0; d < Dim; ++d) q[d] = i < n ? points[static_cast<size_t>(i) * Dim + d] : 0.f;
  float best[kMaxKnn];  // the `want` smallest squared distances so far, ascending
  int have = 0;
  float worst = std::numeric_limits<float>::infinity();  // best[want - 1] once `have == want`
  for (int base = 0; base < n; base += kKnnTile) {
    const int m = min(kKnnTile, n - base);
    __syncthreads();
    for (int t = threadIdx.x; t < m * Dim; t += blockDim.x) tile[t] = points[static_cast<size_t>(base) * Dim + t];
    __syncthreads();
    if (i >= n) continue;
    for (int j = 0; j < m; ++j) {
      if (base + j == i) continue;
      float d2 = 0.f;
#pragma unroll
      for (int d = 0; d < Dim; ++d) {
        const float diff = __fsub_rn(q[d], tile[j * Dim + d]);
        d2 = __fadd_rn(d2, __fmul_rn(diff, diff));
      }
      if (have == want && !(d2 < worst)) continue;
      int pos = have < want ? have++ : want - 1;
      while (pos > 0 && best[pos - 1] > d2) {
        best[pos] = best[pos - 1];
        --pos;
      }
      best[pos] = d2;
      if (have == want) worst = best[want - 1];
    }
  }
  if (i >= n) return;
  double sum = 0.0;
  for (int j = 0; j < have; ++j) sum += static_cast<double>(best[j]);
  out[i] = have > 0 ? sum / have : -1.0;
}

}  // namespace

void meanSquaredKnnDistancesCuda(const float* points, int64_t n, int dim, int k, double* out, void* stream_ptr) {
  const char* fn = "meanSquaredKnnDistancesCuda";
  if (n < 0 || n > std::numeric_limits<int>::max()) throwInputError(fn, "n", n, "must be in [0, 2^31)");
  if (dim != 2 && dim != 3) throwInputError(fn, "dim", dim, "must be 2 or 3");
  if (k < 1 || k > kMaxKnn) throwInputError(fn, "k", k, "must be in [1, " + std::to_string(kMaxKnn) + "]");
  if (n == 0) return;
  if (!points || !out) throwInputError(fn, "points and out must be non-null device pointers");
  const int want = static_cast<int>(std::min<int64_t>(k, n - 1));  // 0 when n == 1: out = -1
  const unsigned blocks = static_cast<unsigned>((n + kKnnBlock - 1) / kKnnBlock);
  const cudaStream_t stream = static_cast<cudaStream_t>(stream_ptr);
  if (dim == 2)
    knnMeanSquaredKernel<2><<<blocks, kKnnBlock, 0, stream>>>(points, static_cast<int>(n), want, out);
  else
    knnMeanSquaredKernel<3><<<blocks, kKnnBlock, 0, stream>>>(points, static_cast<int>(n), want, out);
  GEOGS_CUDA_CHECK_LAUNCH();
}

}  // namespace geogs::raster
