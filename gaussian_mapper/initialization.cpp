#include "gaussian_mapper/initialization.h"

#include <nanoflann.hpp>

#include <algorithm>
#include <array>
#include <cmath>

#include "core/error.h"
#include "gaussian_mapper/torch_utils.h"

#if defined(GEOGS_MAPPER_CUDA) && defined(GEOGS_HAVE_CUDA_KERNELS)
#include <c10/cuda/CUDAGuard.h>

#include "cuda_rasterizer/cuda_ops.h"
#define GEOGS_CUDA_KNN 1
#endif

namespace geogs::mapper {

namespace {

torch::TensorOptions floatOn(const torch::Device& device) {
  return torch::TensorOptions().dtype(torch::kFloat32).device(device);
}

/// (3, 4) float tensor [R | t] of an isometry.
torch::Tensor rigidTensor(const Eigen::Isometry3d& T, const torch::Device& device) {
  torch::Tensor m = torch::empty({3, 4}, torch::kFloat32);
  auto a = m.accessor<float, 2>();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) a[r][c] = static_cast<float>(T.matrix()(r, c));
  return toDeviceAsync(m, device);  // a pageable upload would wait for the stream (each seeding / ED transform)
}

GaussianSeeds emptySeeds(const torch::Device& device) {
  GaussianSeeds s;
  s.points_in_world = torch::empty({0, 3}, floatOn(device));
  s.colors = torch::empty({0, 3}, floatOn(device));
  s.depths = torch::empty({0}, floatOn(device));
  s.mean_focal = torch::empty({0}, floatOn(device));
  s.source_keyframe = torch::empty({0}, torch::TensorOptions().dtype(torch::kInt64).device(device));
  s.spacing_px = torch::empty({0}, floatOn(device));
  return s;
}

/// (n, Dim) float points, row-major, for nanoflann.
template <int Dim>
struct PointsAdaptor {
  const float* data;
  size_t n;
  size_t kdtree_get_point_count() const { return n; }
  float kdtree_get_pt(size_t idx, size_t dim) const { return data[Dim * idx + dim]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};

/// For each of the n points (Dim floats each): the mean squared distance to its k nearest OTHER points
/// (fewer when n - 1 < k), or -1 for a point with no other point. k <= 32.
template <int Dim>
std::vector<double> meanSquaredKnnDistances(const float* points, size_t n, int k) {
  std::vector<double> out(n, -1.0);
  if (n < 2) return out;
  PointsAdaptor<Dim> cloud{points, n};
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, PointsAdaptor<Dim>>,
                                                   PointsAdaptor<Dim>, Dim, uint32_t>;
  // Leaf size 10: nanoflann's default trade-off between tree depth and brute-force leaf scans.
  Tree tree(Dim, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  const size_t want = static_cast<size_t>(std::min<int64_t>(std::min(k, 32), static_cast<int64_t>(n) - 1)) + 1;  // +1: itself
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < static_cast<int64_t>(n); ++i) {
    uint32_t idx[33];
    float d2[33];
    const size_t got = tree.knnSearch(points + Dim * i, want, idx, d2);
    double sum = 0;
    int cnt = 0;
    for (size_t j = 0; j < got; ++j) {
      if (idx[j] == static_cast<uint32_t>(i)) continue;
      if (cnt == static_cast<int>(want) - 1) break;
      sum += static_cast<double>(d2[j]);
      ++cnt;
    }
    if (cnt > 0) out[static_cast<size_t>(i)] = sum / cnt;
  }
  return out;
}

/// The exact grid search behind meanSquaredKnnDistances{2d,3d}Grid: points binned into cubic cells holding
/// ~k points each, each query scanning rings of cells (Chebyshev distance r = 0, 1, ...) until the k-th
/// distance found is shorter than any point outside the rings can be. Distances are the k-d tree's floats
/// (nanoflann's L2_Simple_Adaptor<float>: d0*d0 + d1*d1 [+ d2*d2], in that order) and the k smallest are summed
/// ascending in double, as from the tree, so both give the same doubles.
template <int Dim>
std::vector<double> meanSquaredKnnDistancesGrid(const float* p, size_t n, int k) {
  static_assert(Dim == 2 || Dim == 3, "2D or 3D points");
  std::vector<double> out(n, -1.0);
  if (n < 2) return out;
  const int want = static_cast<int>(std::min<int64_t>(std::min(k, 32), static_cast<int64_t>(n) - 1));
  // The grid spans the points' extent: image points' bounding box (2D); for 3D clouds the robust extent (0.5 %
  // to 99.5 % on each axis, so that a few far depth points do not coarsen it), points outside being binned into
  // the border cells. That keeps the search exact: a point binned inward is only farther from every query than
  // its cell says, which the ring bound below allows.
  std::array<float, Dim> lo, hi;
  if constexpr (Dim == 2) {
    for (int d = 0; d < Dim; ++d) lo[d] = hi[d] = p[d];
    for (size_t i = 1; i < n; ++i)
      for (int d = 0; d < Dim; ++d) lo[d] = std::min(lo[d], p[Dim * i + d]), hi[d] = std::max(hi[d], p[Dim * i + d]);
  } else {
    std::vector<float> axis(n);
    const size_t a = n / 200, b = n - 1 - n / 200;
    for (int d = 0; d < Dim; ++d) {
      for (size_t i = 0; i < n; ++i) axis[i] = p[Dim * i + d];
      std::nth_element(axis.begin(), axis.begin() + static_cast<std::ptrdiff_t>(a), axis.end());
      lo[d] = axis[a];
      std::nth_element(axis.begin(), axis.begin() + static_cast<std::ptrdiff_t>(b), axis.end());
      hi[d] = axis[b];
    }
  }
  std::array<double, Dim> span;
  double widest = 0;
  for (int d = 0; d < Dim; ++d) {
    span[d] = static_cast<double>(hi[d]) - static_cast<double>(lo[d]);
    widest = std::max(widest, span[d]);
  }
  // Cells holding ~`want` points where the points lie: image points fill their rectangle (2D); seed clouds lie
  // on surfaces (3D), whose area is taken as that of the box's three faces at a corner (ab + bc + ca: a room's
  // floor and two walls). At most 2048 (2D) / 256 (3D) cells a side and ~8 cells per point.
  double area = 0;
  if constexpr (Dim == 2) area = span[0] * span[1];
  else area = span[0] * span[1] + span[1] * span[2] + span[2] * span[0];
  const double max_side = Dim == 2 ? 2048.0 : 256.0;
  double cell = std::sqrt(std::max(area, Dim == 2 ? 1.0 : 1e-12) * want / static_cast<double>(n));
  cell = std::max({cell, Dim == 2 ? 1e-3 : 1e-6, widest / max_side});
  std::array<int, Dim> g;
  size_t n_cells = 0;
  for (;;) {
    n_cells = 1;
    for (int d = 0; d < Dim; ++d) {
      g[d] = static_cast<int>(span[d] / cell) + 1;
      n_cells *= static_cast<size_t>(g[d]);
    }
    if (n_cells <= 8 * n + 64) break;
    cell *= 1.25;
  }
  auto coord = [&](size_t i, int d) {
    const double x = (static_cast<double>(p[Dim * i + d]) - static_cast<double>(lo[d])) / cell;
    return std::clamp(static_cast<int>(std::floor(x)), 0, g[d] - 1);
  };
  auto flat = [&](const std::array<int, Dim>& c) {
    size_t f = static_cast<size_t>(c[Dim - 1]);
    for (int d = Dim - 2; d >= 0; --d) f = f * static_cast<size_t>(g[d]) + static_cast<size_t>(c[d]);
    return f;
  };
  // Points by cell (CSR): start[c] .. start[c + 1] in `order`, ascending point index within a cell.
  std::vector<int> start(n_cells + 1, 0), order(n);
  std::vector<std::array<int, Dim>> cell_of(n);
  for (size_t i = 0; i < n; ++i) {
    for (int d = 0; d < Dim; ++d) cell_of[i][d] = coord(i, d);
    ++start[flat(cell_of[i]) + 1];
  }
  for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (size_t i = 0; i < n; ++i) order[static_cast<size_t>(fill[flat(cell_of[i])]++)] = static_cast<int>(i);
  }
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < static_cast<int64_t>(n); ++i) {
    const float* q = p + Dim * i;
    const std::array<int, Dim>& qc = cell_of[static_cast<size_t>(i)];
    float best[32];  // the `want` smallest squared distances so far, ascending
    int have = 0;
    auto scanCell = [&](const std::array<int, Dim>& c) {
      const size_t f = flat(c);
      for (int j = start[f]; j < start[f + 1]; ++j) {
        const size_t o = static_cast<size_t>(order[static_cast<size_t>(j)]);
        if (o == static_cast<size_t>(i)) continue;
        float d2 = 0;
        for (int d = 0; d < Dim; ++d) {
          const float diff = q[d] - p[Dim * o + d];
          d2 += diff * diff;
        }
        if (have == want && !(d2 < best[want - 1])) continue;
        int pos = have < want ? have++ : want - 1;
        while (pos > 0 && best[pos - 1] > d2) {
          best[pos] = best[pos - 1];
          --pos;
        }
        best[pos] = d2;
      }
    };
    for (int r = 0;; ++r) {
      // Ring r: the cells at Chebyshev distance exactly r from the query's cell.
      std::array<int, Dim> c;
      if constexpr (Dim == 2) {
        for (int dv = -r; dv <= r; ++dv) {
          c[1] = qc[1] + dv;
          if (c[1] < 0 || c[1] >= g[1]) continue;
          const int step = (dv == -r || dv == r) ? 1 : 2 * r;
          for (int du = -r; du <= r; du += step > 0 ? step : 1) {
            c[0] = qc[0] + du;
            if (c[0] >= 0 && c[0] < g[0]) scanCell(c);
          }
        }
      } else {
        for (int dw = -r; dw <= r; ++dw) {
          c[2] = qc[2] + dw;
          if (c[2] < 0 || c[2] >= g[2]) continue;
          for (int dv = -r; dv <= r; ++dv) {
            c[1] = qc[1] + dv;
            if (c[1] < 0 || c[1] >= g[1]) continue;
            const bool on_face = dw == -r || dw == r || dv == -r || dv == r;
            const int step = on_face ? 1 : 2 * r;
            for (int du = -r; du <= r; du += step > 0 ? step : 1) {
              c[0] = qc[0] + du;
              if (c[0] >= 0 && c[0] < g[0]) scanCell(c);
            }
          }
        }
      }
      // Cells beyond ring r are at least r whole cells away from the query.
      const double reach = static_cast<double>(r) * cell;
      bool covered = true;
      for (int d = 0; d < Dim; ++d) covered = covered && qc[d] - r <= 0 && qc[d] + r >= g[d] - 1;
      // (Strictly inside, with a margin for the float rounding of a farther point's distance.)
      if (covered || (have == want && static_cast<double>(best[want - 1]) < reach * reach * (1 - 1e-6))) break;
    }
    double sum = 0;
    for (int j = 0; j < have; ++j) sum += static_cast<double>(best[j]);
    if (have > 0) out[static_cast<size_t>(i)] = sum / have;
  }
  return out;
}

}  // namespace

namespace detail {

std::vector<double> meanSquaredKnnDistances2dKdTree(const float* uv, size_t n, int k) {
  return meanSquaredKnnDistances<2>(uv, n, k);
}
std::vector<double> meanSquaredKnnDistances2dGrid(const float* uv, size_t n, int k) {
  return meanSquaredKnnDistancesGrid<2>(uv, n, k);
}
std::vector<double> meanSquaredKnnDistances3dKdTree(const float* xyz, size_t n, int k) {
  return meanSquaredKnnDistances<3>(xyz, n, k);
}
std::vector<double> meanSquaredKnnDistances3dGrid(const float* xyz, size_t n, int k) {
  return meanSquaredKnnDistancesGrid<3>(xyz, n, k);
}

torch::Tensor meanSquaredKnnDistancesOf(const torch::Tensor& points, int k) {
  const char* where = "meanSquaredKnnDistancesOf";
  checkShape(points, {-1, -1}, where, "points");
  const int64_t n = points.size(0), dim = points.size(1);
  if (dim != 2 && dim != 3) throwInputError(where, "points columns", dim, "must be 2 or 3");
  if (k < 1 || k > 32) throwInputError(where, "k", k, "must be in [1, 32]");
  const auto dbl = torch::TensorOptions().dtype(torch::kFloat64).device(points.device());
  if (n == 0) return torch::empty({0}, dbl);
  const torch::Tensor p = points.to(torch::kFloat32).contiguous();
#ifdef GEOGS_CUDA_KNN
  if (p.is_cuda() && n <= kCudaKnnMaxPoints) {
    const c10::cuda::CUDAGuard guard(p.device());
    torch::Tensor out = torch::empty({n}, dbl);
    raster::meanSquaredKnnDistancesCuda(p.data_ptr<float>(), n, static_cast<int>(dim), k, out.data_ptr<double>(),
                                        currentCudaStream(p.device()));
    return out;
  }
#endif
  const torch::Tensor host = p.to(torch::kCPU);
  const std::vector<double> d2 = dim == 2 ? meanSquaredKnnDistancesGrid<2>(host.data_ptr<float>(), static_cast<size_t>(n), k)
                                          : meanSquaredKnnDistancesGrid<3>(host.data_ptr<float>(), static_cast<size_t>(n), k);
  return torch::from_blob(const_cast<double*>(d2.data()), {n}, torch::kFloat64).to(points.device(), /*non_blocking=*/false,
                                                                                    /*copy=*/true);
}

}  // namespace detail

void GaussianSeeds::append(const GaussianSeeds& other) {
  if (other.empty()) return;
  if (empty()) {
    *this = other;
    return;
  }
  points_in_world = torch::cat({points_in_world, other.points_in_world}, 0);
  colors = torch::cat({colors, other.colors}, 0);
  depths = torch::cat({depths, other.depths}, 0);
  mean_focal = torch::cat({mean_focal, other.mean_focal}, 0);
  source_keyframe = torch::cat({source_keyframe, other.source_keyframe}, 0);
  spacing_px = torch::cat({spacing_px, other.spacing_px}, 0);
}

namespace {
/// The seed set with `f` applied to each of its six per-row fields.
template <class F>
GaussianSeeds eachField(const GaussianSeeds& in, F f) {
  GaussianSeeds s;
  s.points_in_world = f(in.points_in_world);
  s.colors = f(in.colors);
  s.depths = f(in.depths);
  s.mean_focal = f(in.mean_focal);
  s.source_keyframe = f(in.source_keyframe);
  s.spacing_px = f(in.spacing_px);
  return s;
}

/// sqrt(mean squared distance to the k nearest of `uv` (n, 2) float image points), at least 1 px; (n) float.
torch::Tensor knnFootprintPx(const torch::Tensor& uv, int k) {
  const torch::Tensor d2 = detail::meanSquaredKnnDistancesOf(uv, k);
  return torch::clamp_min(torch::sqrt(torch::clamp_min(d2, 0.0)), 1.0).to(torch::kFloat32);
}
}  // namespace

GaussianSeeds GaussianSeeds::select(const torch::Tensor& mask) const {
  // One mask -> index conversion for the six fields: on CUDA every masked index reads its count from the
  // device, this reads it once.
  const torch::Tensor idx = maskToIndices(mask.to(points_in_world.device()));
  return eachField(*this, [&](const torch::Tensor& t) { return t.index_select(0, idx); });
}

GaussianSeeds GaussianSeeds::head(int64_t n) const {
  if (n >= size()) return *this;
  const int64_t m = std::max<int64_t>(0, n);
  return eachField(*this, [&](const torch::Tensor& t) { return t.narrow(0, 0, m); });
}

torch::Tensor transformPoints(const Eigen::Isometry3d& T, const torch::Tensor& points) {
  const torch::Tensor Rt = rigidTensor(T, points.device());
  using torch::indexing::Slice;
  // point' = R p + t, row-vector form p R^T + t.
  return torch::matmul(points, Rt.index({Slice(), Slice(0, 3)}).t()) + Rt.index({Slice(), 3});
}

torch::Tensor backprojectPixels(const torch::Tensor& pixels_uv, const torch::Tensor& depth,
                                const PinholeIntrinsics& K, const Eigen::Isometry3d& T_world_cam) {
  using torch::indexing::Slice;
  const torch::Tensor uv = pixels_uv.to(torch::kFloat32);
  const torch::Tensor d = depth.to(torch::kFloat32);
  // Paper: p_c = d * K^-1 [u, v, 1]^T = [d (u - cx) / fx, d (v - cy) / fy, d].
  const torch::Tensor x = d * (uv.index({Slice(), 0}) - static_cast<float>(K.cx)) / static_cast<float>(K.fx);
  const torch::Tensor y = d * (uv.index({Slice(), 1}) - static_cast<float>(K.cy)) / static_cast<float>(K.fy);
  const torch::Tensor point_in_cam = torch::stack({x, y, d}, 1);
  // mu = T_wc [p_c; 1] (paper Eq. backproject), first three components.
  return transformPoints(T_world_cam, point_in_cam);
}

GaussianSeeds seedsFromMapPoints(const std::vector<MapPointSeed>& points, const Eigen::Isometry3d& T_cam_world,
                                 const PinholeIntrinsics& intrinsics, uint64_t keyframe_id,
                                 const SeedingOptions& options, const torch::Device& device) {
  // The points are on the host: they are filtered there (finite, depth in range, in order) and go to the
  // device as one (n, 7) block of xyz, rgb, depth, one asynchronous copy and no count to read back.
  std::vector<float> rows;
  rows.reserve(points.size() * 7);
  for (const MapPointSeed& p : points) {
    double d = p.depth_in_keyframe;
    if (!(d > 0)) d = (T_cam_world * p.point_in_world).z();
    float row[7];
    for (int c = 0; c < 3; ++c) {
      row[c] = static_cast<float>(p.point_in_world[c]);
      row[3 + c] = std::clamp(p.color[c], 0.0f, 1.0f);
    }
    row[6] = static_cast<float>(d);
    // Finite position and depth, depth within [min_depth, max_depth], compared in float as a float tensor
    // against a double scalar is.
    const bool finite = std::isfinite(row[0]) && std::isfinite(row[1]) && std::isfinite(row[2]) && std::isfinite(row[6]);
    if (!finite || !(row[6] >= static_cast<float>(options.min_depth)) || !(row[6] <= static_cast<float>(options.max_depth)))
      continue;
    rows.insert(rows.end(), row, row + 7);
  }
  const int64_t n = static_cast<int64_t>(rows.size() / 7);
  if (n == 0) return emptySeeds(device);
  const torch::Tensor block =
      toDeviceAsync(torch::from_blob(rows.data(), {n, 7}, torch::kFloat32), device);
  using torch::indexing::Slice;
  GaussianSeeds s;
  s.points_in_world = block.index({Slice(), Slice(0, 3)}).contiguous();
  s.colors = block.index({Slice(), Slice(3, 6)}).contiguous();
  s.depths = block.index({Slice(), 6}).contiguous();
  s.mean_focal = torch::full({n}, static_cast<float>(intrinsics.meanFocal()), floatOn(device));
  s.source_keyframe = torch::full({n}, static_cast<int64_t>(keyframe_id),
                                  torch::TensorOptions().dtype(torch::kInt64).device(device));
  setSamplingSpacing(s, static_cast<double>(intrinsics.width) * intrinsics.height);
  return s;
}

GaussianSeeds seedsFromDepthAtPixels(const torch::Tensor& depth, const torch::Tensor& rgb,
                                     const torch::Tensor& pixels_uv, const PinholeIntrinsics& intrinsics,
                                     const Eigen::Isometry3d& T_world_cam, uint64_t keyframe_id,
                                     const SeedingOptions& options) {
  using torch::indexing::Slice;
  const int64_t H = depth.size(0), W = depth.size(1);
  if (pixels_uv.numel() == 0) return seedsAtValidDepthPixels(depth, rgb, pixels_uv, intrinsics, T_world_cam, keyframe_id);
  const torch::Tensor uv = pixels_uv.to(depth.device()).to(torch::kInt64);
  const torch::Tensor u = uv.index({Slice(), 0}), v = uv.index({Slice(), 1});
  const torch::Tensor inside = (u >= 0) & (u < W) & (v >= 0) & (v < H);
  // Depth at every pixel (clamped into the image: the outside ones are dropped here), then one selection of
  // the pixels inside with valid depth: the one host read (the seed count).
  const torch::Tensor d = depth.reshape({-1}).index_select(0, v.clamp(0, H - 1) * W + u.clamp(0, W - 1));
  const torch::Tensor keep = maskToIndices(inside & torch::isfinite(d) & (d > options.min_depth) & (d < options.max_depth));
  return seedsAtValidDepthPixels(depth, rgb, uv.index_select(0, keep), intrinsics, T_world_cam, keyframe_id);
}

GaussianSeeds seedsAtValidDepthPixels(const torch::Tensor& depth, const torch::Tensor& rgb, const torch::Tensor& pixels_uv,
                                      const PinholeIntrinsics& intrinsics, const Eigen::Isometry3d& T_world_cam,
                                      uint64_t keyframe_id) {
  using torch::indexing::Slice;
  const torch::Device device = depth.device();
  const int64_t H = depth.size(0), W = depth.size(1);
  if (rgb.dim() != 3 || rgb.size(0) != 3 || rgb.size(1) != H || rgb.size(2) != W)
    throwInputError("seedsAtValidDepthPixels", "rgb shape", rgb.sizes(), "must be (3, H, W) matching depth");
  if (pixels_uv.numel() == 0) return emptySeeds(device);
  const torch::Tensor uv = pixels_uv.to(device).to(torch::kInt64);
  const torch::Tensor lin = uv.index({Slice(), 1}) * W + uv.index({Slice(), 0});
  GaussianSeeds s;
  s.depths = depth.reshape({-1}).index_select(0, lin).contiguous();
  s.points_in_world = backprojectPixels(uv, s.depths, intrinsics, T_world_cam);
  s.colors = rgb.reshape({3, -1}).index_select(1, lin).t().clamp(0.0, 1.0).contiguous();
  const int64_t n = s.depths.size(0);
  s.mean_focal = torch::full({n}, static_cast<float>(intrinsics.meanFocal()), floatOn(device));
  s.source_keyframe = torch::full({n}, static_cast<int64_t>(keyframe_id),
                                  torch::TensorOptions().dtype(torch::kInt64).device(device));
  setSamplingSpacing(s, static_cast<double>(W) * H);
  return s;
}

torch::Tensor projectToPixels(const torch::Tensor& points_in_world, const Eigen::Isometry3d& T_cam_world,
                              const PinholeIntrinsics& K) {
  using torch::indexing::Slice;
  if (points_in_world.size(0) == 0)
    return torch::empty({0, 2}, torch::TensorOptions().dtype(torch::kInt64).device(points_in_world.device()));
  const torch::Tensor pc = transformPoints(T_cam_world, points_in_world);
  const torch::Tensor z = pc.index({Slice(), 2});
  const torch::Tensor zs = z.clamp_min(1e-9);
  const torch::Tensor u = torch::round(pc.index({Slice(), 0}) / zs * static_cast<float>(K.fx) + static_cast<float>(K.cx));
  const torch::Tensor v = torch::round(pc.index({Slice(), 1}) / zs * static_cast<float>(K.fy) + static_cast<float>(K.cy));
  const torch::Tensor ok = (z > 0) & (u >= 0) & (u <= K.width - 1) & (v >= 0) & (v <= K.height - 1);
  return torch::stack({u, v}, 1).index_select(0, maskToIndices(ok)).to(torch::kInt64);  // one host read
}

torch::Tensor keypointPixels(const std::vector<Eigen::Vector2f>& keypoints, const PinholeIntrinsics& S,
                             const PinholeIntrinsics& T, const torch::Device& device) {
  const auto opts = torch::TensorOptions().dtype(torch::kInt64).device(device);
  std::vector<int64_t> uv;
  uv.reserve(keypoints.size() * 2);
  for (const Eigen::Vector2f& k : keypoints) {
    const double u = std::round((static_cast<double>(k.x()) - S.cx) * T.fx / S.fx + T.cx);
    const double v = std::round((static_cast<double>(k.y()) - S.cy) * T.fy / S.fy + T.cy);
    if (!(u >= 0 && v >= 0 && u <= T.width - 1 && v <= T.height - 1)) continue;
    uv.push_back(static_cast<int64_t>(u));
    uv.push_back(static_cast<int64_t>(v));
  }
  if (uv.empty()) return torch::empty({0, 2}, opts);
  const torch::Tensor p = torch::tensor(uv, torch::kInt64).view({-1, 2});
  return toDeviceAsync(std::get<0>(torch::unique_dim(p, 0)), device);
}

torch::Tensor gridPixels(int width, int height, int stride, const torch::Device& device) {
  if (stride <= 0) throwInputError("gridPixels", "stride", stride, "must be > 0");
  auto opts = torch::TensorOptions().dtype(torch::kInt64).device(device);
  const torch::Tensor us = torch::arange(stride / 2, width, stride, opts);
  const torch::Tensor vs = torch::arange(stride / 2, height, stride, opts);
  const auto grid = torch::meshgrid({vs, us}, "ij");
  return torch::stack({grid[1].reshape({-1}), grid[0].reshape({-1})}, 1);
}

torch::Tensor cameraAwareScales(const torch::Tensor& depths, const torch::Tensor& mean_focal, double lambda) {
  // Paper Eq. (cone): s_cam(d) = lambda * d / f_bar.
  return static_cast<float>(lambda) * depths / mean_focal;
}

torch::Tensor cameraAwareScales(const torch::Tensor& depths, const torch::Tensor& mean_focal,
                                const torch::Tensor& lambda) {
  return lambda * depths / mean_focal;
}

void setSamplingSpacing(GaussianSeeds& seeds, double area_px) {
  const int64_t n = seeds.size();
  if (n == 0) return;
  seeds.spacing_px = torch::full({n}, static_cast<float>(std::sqrt(area_px / static_cast<double>(n))),
                                 floatOn(seeds.points_in_world.device()));
}

torch::Tensor coverageLambda(const torch::Tensor& spacing_px, double initial_opacity, double coverage) {
  const double factor = std::sqrt(-std::log1p(-coverage) / (2.0 * M_PI * initial_opacity));
  return static_cast<float>(factor) * spacing_px;
}

void setFootprintSpacing(const std::vector<GaussianSeeds*>& sets, const Eigen::Isometry3d& T_cam_world,
                         const PinholeIntrinsics& K, int k) {
  // Project every seed of every set (in double, on the seeds' device); keep those in front of the camera and
  // inside the image, in set order, then row order.
  std::vector<GaussianSeeds*> used;
  std::vector<torch::Tensor> u_parts, v_parts, in_parts;
  for (GaussianSeeds* s : sets) {
    if (s->empty()) continue;
    const torch::Tensor pc = transformPoints(T_cam_world, s->points_in_world).to(torch::kFloat64);
    const torch::Tensor z = pc.select(1, 2);
    const torch::Tensor u = pc.select(1, 0) / z * K.fx + K.cx, v = pc.select(1, 1) / z * K.fy + K.cy;
    in_parts.push_back((z > 0) & (u >= -0.5) & (v >= -0.5) & (u <= K.width - 0.5) & (v <= K.height - 0.5));
    u_parts.push_back(u);
    v_parts.push_back(v);
    used.push_back(s);
  }
  if (used.empty()) return;
  const torch::Tensor rows = maskToIndices(torch::cat(in_parts));  // the one host read: the projected count
  const int64_t n = rows.size(0);
  if (n <= static_cast<int64_t>(k)) return;
  const torch::Tensor uv =
      torch::stack({torch::cat(u_parts).index_select(0, rows), torch::cat(v_parts).index_select(0, rows)}, 1).to(torch::kFloat32);
  // Exact k-NN among the projected seeds (the CUDA kernel on the GPU, the grid search on the host: the same
  // doubles); an ED step at 640x480 draws ~50k pixels without its focal bound, ~8k with geo's.
  const torch::Tensor spacing = knnFootprintPx(uv, k);
  // Write back: the sets' spacings end to end, the projected rows overwritten, then split per set.
  std::vector<torch::Tensor> old;
  for (GaussianSeeds* s : used) old.push_back(s->spacing_px.to(torch::kFloat32));
  torch::Tensor all = torch::cat(old).index_copy_(0, rows, spacing);
  int64_t offset = 0;
  for (GaussianSeeds* s : used) {
    s->spacing_px = all.narrow(0, offset, s->size()).clone();
    offset += s->size();
  }
}

void setFootprintSpacingAtPixels(GaussianSeeds& seeds, const torch::Tensor& pixels_uv, int k) {
  const int64_t n = seeds.size();
  checkShape(pixels_uv, {n, 2}, "setFootprintSpacingAtPixels", "pixels_uv");
  if (n <= static_cast<int64_t>(k)) return;
  // Integer pixel coordinates are exact in float: the k-NN's distances are exact too.
  seeds.spacing_px = knnFootprintPx(pixels_uv.to(torch::kFloat32), k);
}

torch::Tensor cameraAwareScales(const GaussianSeeds& seeds, const SeedingOptions& options, double initial_opacity) {
  if (options.cs_lambda_rule == CsLambdaRule::kFixed)
    return cameraAwareScales(seeds.depths, seeds.mean_focal, options.cs_lambda);
  return cameraAwareScales(seeds.depths, seeds.mean_focal,
                           coverageLambda(seeds.spacing_px, initial_opacity, options.cs_coverage));
}

torch::Tensor knnScales(const torch::Tensor& points, int k, const torch::Tensor& fallback) {
  const int64_t n = points.size(0);
  if (n == 0) return torch::empty({0}, points.options());
  // Exact k-NN (the CUDA kernel on the GPU, the grid search on the host: the k-d tree's doubles, bit for bit);
  // -1 for a lone point, which then takes its fallback.
  const torch::Tensor d2 = detail::meanSquaredKnnDistancesOf(points, k);
  // 3DGS: dist2 = clamp_min(mean squared 3-NN distance, 1e-7); scale = sqrt(dist2).
  const torch::Tensor scales = torch::sqrt(torch::clamp_min(d2, 1e-7)).to(torch::kFloat32);
  return torch::where(d2 >= 0, scales, fallback.to(scales.options()));
}

torch::Tensor initialScales(const GaussianSeeds& seeds, const SeedingOptions& options) {
  const torch::Tensor cs = cameraAwareScales(seeds, options, options.initial_opacity);
  if (options.scale_rule == ScaleInitRule::kCameraAware) return cs;
  return knnScales(seeds.points_in_world, options.knn_k, cs);
}

}  // namespace geogs::mapper
