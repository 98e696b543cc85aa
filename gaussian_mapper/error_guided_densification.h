// The paper's Error-guided Densification (ED, Sec. "Error-guided Densification"): every K_ED iterations
// render the current keyframe, take the per-pixel photometric residual, keep pixels with a large
// residual, valid depth and no depth edge, draw N = 50% of them with probability proportional to the
// residual, and spawn one Gaussian per drawn pixel at its back-projected depth.
//
// Everything is torch ops on the images' device (no per-pixel host loop); the only host reads are the
// candidate count (to size N) and nothing else.
#pragma once

#include <torch/torch.h>

#include <Eigen/Geometry>
#include <cstdint>

#include "core/camera.h"
#include "gaussian_mapper/initialization.h"
#include "gaussian_mapper/mapper_options.h"

namespace geogs::mapper {

/// Residual e(u,v) for colours in [0, 1]: kL1 (paper Eq. residual_map) sum_c |I_hat_c(u,v) - I_c(u,v)|,
/// kMeanRgb the same / 3. Inputs rendered, target: (3, H, W) -> (H, W).
torch::Tensor edResidualMap(const torch::Tensor& rendered, const torch::Tensor& target, EdResidualNorm norm);

/// Depth-edge score (paper): g(u,v) = max(|D(u+1,v) - D(u,v)|, |D(u,v+1) - D(u,v)|), metres, (H, W).
/// The forward neighbour of the last column/row does not exist: that term is 0. A neighbour without
/// valid depth (<= 0 or non-finite) makes the score +inf (a hole border is treated as an edge).
torch::Tensor edDepthEdgeScore(const torch::Tensor& depth);

/// Candidate set V (paper Eq. ed_candidates): e > tau, depth valid (finite, in (min_depth, max_depth)),
/// g < delta. (H, W) bool.
torch::Tensor edCandidateMask(const torch::Tensor& residual, const torch::Tensor& depth,
                              const ErrorGuidedDensificationOptions& options, double min_depth, double max_depth);

/// Number of pixels ED draws from `num_candidates`: ceil(sample_fraction * |V|), at most max_spawn_per_step
/// when that is > 0.
int64_t edSampleCount(int64_t num_candidates, const ErrorGuidedDensificationOptions& options);

/// Draws edSampleCount(|V|) distinct candidate pixels with probability proportional to the residual
/// (pi(u,v) ∝ e(u,v) on V; torch::multinomial without replacement with a generator seeded by `seed`,
/// on the residual's device). Returns (M, 2) int64 pixel coordinates (u, v).
torch::Tensor edSamplePixels(const torch::Tensor& residual, const torch::Tensor& candidates,
                             const ErrorGuidedDensificationOptions& options, uint64_t seed);

/// What one ED step produced.
struct EdStepResult {
  GaussianSeeds seeds;             ///< one per drawn pixel: back-projected point, observed colour, depth
  int64_t num_candidates = 0;      ///< |V|
  double mean_residual = 0.0;      ///< mean e over the whole image (diagnostics)
};

/// One ED step on a rendered keyframe: `rendered` and `target` (3, H, W) in [0, 1], `depth` (H, W) metres
/// at the resolution of `intrinsics`, pose T_world_cam (paper's T^t_wc). Seeds carry the observed colour
/// I(u, v), the depth d and the keyframe's mean focal length (for the CS scale lambda d / f).
EdStepResult errorGuidedSeeds(const torch::Tensor& rendered, const torch::Tensor& target, const torch::Tensor& depth,
                              const PinholeIntrinsics& intrinsics, const Eigen::Isometry3d& T_world_cam,
                              uint64_t keyframe_id, const ErrorGuidedDensificationOptions& options,
                              const SeedingOptions& seeding, uint64_t seed);

/// A torch generator for `device` seeded with `seed` (CPU or CUDA; same spelling in libtorch 1.13 and 2.x).
at::Generator makeSeededGenerator(const torch::Device& device, uint64_t seed);

}  // namespace geogs::mapper
