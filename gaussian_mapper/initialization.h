// Seeding new Gaussians: where they come from (SLAM map points, depth at keypoints, depth on a pixel grid)
// and their initial isotropic scale (Photo-SLAM / 3DGS k-NN rule, or the paper's camera-aware rule).
//
// All tensors live on the caller's device; back-projection and scale rules are torch ops. Only the k-NN
// search runs on the host (an exact grid search over the new points of one batch, as 3DGS's distCUDA2 does
// over the initial cloud; it returns nanoflann's k-d tree results bit for bit).
#pragma once

#include <torch/torch.h>

#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "core/camera.h"
#include "core/keyframe_messages.h"
#include "gaussian_mapper/mapper_options.h"

namespace geogs::mapper {

/// Candidate Gaussians before they enter the model. All tensors have N rows (float32 unless noted).
struct GaussianSeeds {
  torch::Tensor points_in_world;  ///< (N, 3)
  torch::Tensor colors;           ///< (N, 3) RGB in [0, 1]
  torch::Tensor depths;           ///< (N) depth of the point in the keyframe that observed it (metres)
  torch::Tensor mean_focal;       ///< (N) (fx + fy) / 2 of that keyframe's camera at training resolution
  torch::Tensor source_keyframe;  ///< (N) int64 id of that keyframe (loop corrections move seeds with it)
  /// (N) sampling spacing in training pixels of the set the seed came from: sqrt(area / seeds), the
  /// mean distance between neighbouring seeds of that set in its keyframe's image (the coverage rule of
  /// CS's lambda reads it; see coverageLambda).
  torch::Tensor spacing_px;

  int64_t size() const { return points_in_world.defined() ? points_in_world.size(0) : 0; }
  bool empty() const { return size() == 0; }
  /// Concatenates `other` (same device) after this.
  void append(const GaussianSeeds& other);
  /// Rows where `mask` (N, bool) is true (one host read on CUDA).
  GaussianSeeds select(const torch::Tensor& mask) const;
  /// The first min(n, size()) rows (no host read).
  GaussianSeeds head(int64_t n) const;
};

/// pixel -> camera -> world (paper Eq. backproject): p_c = d K^-1 [u v 1]^T, mu = T_world_cam p_c.
/// `pixels_uv` (M, 2) float pixel coordinates (pixel centres at integers), `depth` (M) metres.
torch::Tensor backprojectPixels(const torch::Tensor& pixels_uv, const torch::Tensor& depth,
                                const PinholeIntrinsics& intrinsics, const Eigen::Isometry3d& T_world_cam);

/// Applies a rigid transform to (N, 3) points: T * p.
torch::Tensor transformPoints(const Eigen::Isometry3d& T, const torch::Tensor& points);

/// Seeds from SLAM map points observed by keyframe `keyframe_id` with pose T_cam_world. A point whose
/// depth_in_keyframe is unknown (<= 0) gets its depth from the keyframe pose (z of point_in_cam).
/// Points behind the camera or outside [min_depth, max_depth] are dropped.
GaussianSeeds seedsFromMapPoints(const std::vector<MapPointSeed>& points, const Eigen::Isometry3d& T_cam_world,
                                 const PinholeIntrinsics& intrinsics, uint64_t keyframe_id,
                                 const SeedingOptions& options, const torch::Device& device);

/// Seeds from the depth map at the given integer pixels (M, 2) int64 (u, v): Photo-SLAM's RGB-D
/// "inactive geometric densification" at keypoints, or a pixel grid. `depth` (H, W) metres (0 invalid),
/// `rgb` (3, H, W) in [0, 1], both at the resolution of `intrinsics`. Pixels outside the image or without
/// valid depth in [min_depth, max_depth] are dropped.
GaussianSeeds seedsFromDepthAtPixels(const torch::Tensor& depth, const torch::Tensor& rgb,
                                     const torch::Tensor& pixels_uv, const PinholeIntrinsics& intrinsics,
                                     const Eigen::Isometry3d& T_world_cam, uint64_t keyframe_id,
                                     const SeedingOptions& options);
/// The same for pixels already known to be inside the image with valid depth (ED draws only such pixels): no
/// selection, so no host read.
GaussianSeeds seedsAtValidDepthPixels(const torch::Tensor& depth, const torch::Tensor& rgb, const torch::Tensor& pixels_uv,
                                      const PinholeIntrinsics& intrinsics, const Eigen::Isometry3d& T_world_cam,
                                      uint64_t keyframe_id);

/// Integer pixels where world points project inside the image (in front of the camera), (M, 2) int64.
torch::Tensor projectToPixels(const torch::Tensor& points_in_world, const Eigen::Isometry3d& T_cam_world,
                              const PinholeIntrinsics& intrinsics);

/// Keypoints given in the pixels of `source` (the keyframe message's images) as integer pixels of
/// `target` (the same camera at the training resolution): u_t = (u_s - cx_s) fx_t / fx_s + cx_t, rounded;
/// outside the image dropped, repeats (several keypoints in one training pixel) kept once. (M, 2) int64.
torch::Tensor keypointPixels(const std::vector<Eigen::Vector2f>& keypoints, const PinholeIntrinsics& source,
                             const PinholeIntrinsics& target, const torch::Device& device);

/// Regular grid of pixels (u, v) = (stride/2 + i*stride, stride/2 + j*stride), (M, 2) int64.
torch::Tensor gridPixels(int width, int height, int stride, const torch::Device& device);

/// 3DGS k-NN scale: sqrt(mean of the squared distances to the k nearest other points), with the squared
/// mean clamped at 1e-7 m^2 (3DGS's clamp for coincident points). (N, 3) -> (N). With fewer than k other
/// points the available ones are used; a lone point gets `fallback` (its camera-aware scale, chosen by the
/// caller) since a distance to nothing is undefined.
torch::Tensor knnScales(const torch::Tensor& points, int k, const torch::Tensor& fallback);

/// Paper Eq. (cone): s_cam(d) = lambda * d / f_bar, f_bar = (fx + fy) / 2. Elementwise on (N) tensors.
torch::Tensor cameraAwareScales(const torch::Tensor& depths, const torch::Tensor& mean_focal, double lambda);
/// The same with a per-seed lambda (N).
torch::Tensor cameraAwareScales(const torch::Tensor& depths, const torch::Tensor& mean_focal,
                                const torch::Tensor& lambda);

/// Sets every seed's spacing_px to sqrt(area_px / size()): the set was sampled over `area_px` training
/// pixels (a keyframe's image, or ED's candidate pixels). No-op on an empty set.
void setSamplingSpacing(GaussianSeeds& seeds, double area_px);

/// Sampling footprint of seeds in the image of the keyframe that placed them (the coverage rule's s):
/// every seed of `sets` that projects in front of the camera T_cam_world (intrinsics = training
/// resolution) gets spacing_px = sqrt(mean squared image distance to its k nearest projected seeds of
/// all `sets` together), at least 1 px (no sampling is finer than the pixels it reads; coincident seeds,
/// e.g. a map point and the depth seed of its keypoint, would give 0). On a regular grid of step s it is
/// s. A seed outside the image, or a set of <= k seeds, keeps its spacing_px (sqrt(area / count)).
void setFootprintSpacing(const std::vector<GaussianSeeds*>& sets, const Eigen::Isometry3d& T_cam_world,
                         const PinholeIntrinsics& intrinsics, int k);

/// The same footprint for seeds placed at known pixels: `pixels_uv` (N, 2) int64 (u, v), row i the pixel
/// of seed i (ED's drawn pixels). The k-NN runs on the pixels themselves instead of the seeds'
/// re-projection (which returns them up to float rounding, inside the image by construction), so no
/// count is read. A set of <= k seeds keeps its spacing_px.
void setFootprintSpacingAtPixels(GaussianSeeds& seeds, const torch::Tensor& pixels_uv, int k);

/// Coverage rule for CS's lambda (our extension; the paper fixes lambda = 1). Seeds on a lattice of
/// spacing s px with opacity o0 and isotropic screen sigma lambda px: a pixel receives the opacity
/// sum_j o0 exp(-r_j^2 / 2 lambda^2) ~ 2 pi o0 lambda^2 / s^2 (the Gaussian's integral per lattice cell),
/// so the seeds alone cover c = 1 - exp(-2 pi o0 lambda^2 / s^2) of it (front-to-back compositing,
/// prod (1 - a_j) ~ exp(-sum a_j) for small a_j). Solved for lambda:
///   lambda = s sqrt(-ln(1 - c) / (2 pi o0)).
/// The paper's lambda = 1 with seeds on every pixel (s = 1) and o0 = 0.1 is c = 1 - e^{-0.2 pi} = 0.467:
/// the rule with that c reproduces the paper where the paper seeds densely, and scales lambda with the
/// seeds' spacing where they are sparse (ORB keypoints: s ~ 4 px at 160x120). Elementwise on spacing (N).
torch::Tensor coverageLambda(const torch::Tensor& spacing_px, double initial_opacity, double coverage);

/// CS scale of each seed (N): lambda d / f with lambda under `options.cs_lambda_rule` (fixed:
/// options.cs_lambda; coverage: coverageLambda of the seed's spacing_px, `initial_opacity` and
/// options.cs_coverage). The mapper's seeds and ED's share it, each with its own initial opacity.
torch::Tensor cameraAwareScales(const GaussianSeeds& seeds, const SeedingOptions& options, double initial_opacity);

/// Initial isotropic scale of each seed under `options.scale_rule`.
torch::Tensor initialScales(const GaussianSeeds& seeds, const SeedingOptions& options);

namespace detail {
/// For each of the n 2D (u, v) / 3D (x, y, z) points (floats, row-major): the mean squared distance to its
/// k (<= 32) nearest other points (fewer when n - 1 < k), -1 when there is no other point. The k-d tree
/// (nanoflann) and an exact grid search that computes the same float distances and sums them in the same order
/// (bit-identical results; the grid is O(n) for image points and surface-like clouds). The mapper uses the
/// grids; the trees are exposed for the tests that hold them equal.
std::vector<double> meanSquaredKnnDistances2dKdTree(const float* uv, size_t n, int k);
std::vector<double> meanSquaredKnnDistances2dGrid(const float* uv, size_t n, int k);
std::vector<double> meanSquaredKnnDistances3dKdTree(const float* xyz, size_t n, int k);
std::vector<double> meanSquaredKnnDistances3dGrid(const float* xyz, size_t n, int k);

/// The grids' results for a tensor of points (n, 2 or 3) on any device, as (n) float64 on that device: on CUDA
/// (a CUDA build) the brute-force kernel meanSquaredKnnDistancesCuda (the same doubles) up to
/// kCudaKnnMaxPoints points, else the host grid. k in [1, 32].
torch::Tensor meanSquaredKnnDistancesOf(const torch::Tensor& points, int k);
/// 2^16, from bench_mapper_core on an H200 host (BENCHMARKS.md, session 18): 2D, 49k points, the kernel 4.8 ms vs
/// the grid 2.6 ms; 130k points 18.3 vs 8.3 ms (the kernel's O(n^2) overtakes the grid's O(n)); 3D, 20k points,
/// 2.0 vs 4.3 ms. Below it the two differ by a few ms at most (planar clouds near the bound favour the grid by
/// ~2x) and the kernel saves the round trip to the host; the seeding and bounded-ED footprint clouds (10^3 -
/// 10^4 points) stay far below, where the kernel's cost is small. Both give the same doubles.
constexpr int64_t kCudaKnnMaxPoints = int64_t{1} << 16;
}  // namespace detail

}  // namespace geogs::mapper
