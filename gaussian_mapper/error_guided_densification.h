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
#include "gaussian_mapper/stage_profile.h"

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
/// The same with |V| = `count` already known (no host read).
torch::Tensor edSamplePixels(const torch::Tensor& residual, const torch::Tensor& candidates,
                             const ErrorGuidedDensificationOptions& options, uint64_t seed, int64_t count);

/// What one ED step produced.
struct EdStepResult {
  GaussianSeeds seeds;             ///< one per drawn pixel: back-projected point, observed colour, depth
  torch::Tensor pixels_uv;         ///< (N, 2) int64 (u, v): the drawn pixel of each seed, row for row
  int64_t num_candidates = 0;      ///< |V|
  double mean_residual = 0.0;      ///< mean e over the whole image (diagnostics)
};

/// One ED step on a rendered keyframe: `rendered` and `target` (3, H, W) in [0, 1], `depth` (H, W) metres
/// at the resolution of `intrinsics`, pose T_world_cam (paper's T^t_wc). Seeds carry the observed colour
/// I(u, v), the depth d and the keyframe's mean focal length (for the CS scale lambda d / f). A `timer` (the
/// mapper's profile) gets the residual, candidates and count read as kEdCandidates; the caller laps the rest.
EdStepResult errorGuidedSeeds(const torch::Tensor& rendered, const torch::Tensor& target, const torch::Tensor& depth,
                              const PinholeIntrinsics& intrinsics, const Eigen::Isometry3d& T_world_cam,
                              uint64_t keyframe_id, const ErrorGuidedDensificationOptions& options,
                              const SeedingOptions& seeding, uint64_t seed, StageTimer* timer = nullptr);

/// ED's downsampling factor k >= 1 for a view of mean focal length f = (fx + fy) / 2 px: the smallest
/// integer with f / k <= max_focal_px, or 1 when max_focal_px is 0 (the paper: ED at the training
/// resolution). A keyframe seeds at its ORB keypoints whatever the training resolution, but per-pixel ED
/// spawns ~(f / f_ED)^2 times more Gaussians at focal f than at f_ED: bounding f_ED keeps ED's share of
/// the map, and its cost per iteration, what it is at the resolution the method was tuned at.
int edDownsampleFactor(const PinholeIntrinsics& intrinsics, double max_focal_px);

/// The view one ED step works on: the keyframe's training view box-downsampled by edDownsampleFactor
/// (image and mask averaged, depth averaged over each block's valid pixels, as the coarse pyramid levels).
struct EdView {
  torch::Tensor image;  ///< (3, H/k, W/k) in [0, 1]
  torch::Tensor depth;  ///< (H/k, W/k) metres, 0 = invalid
  torch::Tensor mask;   ///< (1, H/k, W/k), or undefined when the view has none
  PinholeIntrinsics intrinsics;  ///< of the downsampled view (size floored like the images)
  int factor = 1;                ///< k
};
/// image (3, H, W), depth (H, W), mask (1, H, W) or undefined, intrinsics of size W x H.
EdView edWorkingView(const torch::Tensor& image, const torch::Tensor& depth, const torch::Tensor& mask,
                     const PinholeIntrinsics& intrinsics, double max_focal_px);

/// A torch generator for `device` seeded with `seed` (CPU or CUDA; same spelling in libtorch 1.13 and 2.x).
at::Generator makeSeededGenerator(const torch::Device& device, uint64_t seed);

}  // namespace geogs::mapper
